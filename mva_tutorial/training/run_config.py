"""What a training run is: :class:`TrainConfig` (one run's settings), the named presets
(:class:`Preset`, :data:`PRESETS`: ``reduced``, the shipped CPU recipe, and ``tiny``, a
seconds-long smoke run) and :func:`check_train_views`. :mod:`mva_tutorial.training.train` runs them.

One vocabulary names a run and its data on every command line: :func:`preset` resolves a
preset name or alias (``small`` is ``reduced``), :meth:`TrainConfig.from_preset` expands a
preset into a run and :func:`dataset_config` gives the dataset a preset or dataset name means,
so ``--config small``, ``--config reduced`` and ``--config tiny`` name the same data in
``train``, ``evaluate`` and ``data``.
"""

from __future__ import annotations

import dataclasses
import math
import numbers
import types
from collections.abc import Mapping

from ..data.config import CONFIGS as DATASET_CONFIGS
from ..data.config import INPUT_VIEWS, NOVEL_VIEWS, DatasetConfig
from ..models.methods import MODEL_SIZES
from ..ops.input_checks import check_positive_int

PRETRAIN_STEPS = 5000  # warm-up steps of the per-pixel networks at --config reduced

BUDGET_STEPS: Mapping[str, tuple[int, int]] = types.MappingProxyType({
    "ours": (PRETRAIN_STEPS, 2000),
    "ours_nosym": (6200, 2500),
    "ours_cont": (5750, 2300),
    "dnp": (5550, 2200),
    "r2n2": (0, 4700),
})
"""``method -> (warm-up steps, joint steps)`` of the ``reduced`` preset: equal compute budgets.

Every method gets the seconds that ``ours`` spends on its 5,000 warm-up and 2,000 joint steps,
priced by each method's own seconds per step (``python benchmarks/bench_budget.py``, which
prints this table; the figures and the CPU are in docs/performance.md): a method with cheaper
steps gets more of them. 3D-R2N2 has no warm-up stage."""

UNIFORM_TYPES = 0.3
"""The share of the warm-up with f_theta's type probabilities held uniform in the type
schedule (``--uniform-types 0.3``; DESIGN.md section 7; the paper gives none).

For the first ``round(uniform_types * pretrain_steps)`` warm-up steps, L_c and L_s see
``P^g = 1 / G`` for every type, so all G coordinate heads learn at the same weight and none is
given up early; then the probability head starts from zero (``P`` uniform) and the types
compete on the objective L_c + w_s L_s as it stands (``experiments/type_schedule.py``
measured it; 0.3 has the best validation audit of the schedules measured). The ``reduced``
preset (the shipped ``ours``) and the ``paper`` preset use it; ``tiny`` keeps the plain warm-up
(``uniform_types = 0``)."""

def check_fraction(value, name: str) -> float:
    """``value`` as a float in ``[0, 1]``; ``ValueError`` naming ``name`` otherwise.

    >>> check_fraction(0.6, "uniform_types")
    0.6
    """
    ok = (isinstance(value, numbers.Real) and not isinstance(value, bool)
          and 0.0 <= float(value) <= 1.0)
    if not ok:
        raise ValueError(f"{name} must be a number in [0, 1] (a share of the warm-up steps), "
                         f"got {value!r}")
    return float(value)


@dataclasses.dataclass(frozen=True)
class Preset:
    """A named recipe: which data, which model size, how many steps at which batch and rate.

    ``dataset`` is a key of the dataset configs (``"tiny"`` or ``"small"``), ``model`` the
    size :func:`mva_tutorial.models.methods.model_config` takes (``"default"`` or ``"tiny"``).

    >>> Preset("demo", "tiny", "tiny", 0, 5, 2, 5, 4, 1e-3).steps
    5
    >>> Preset("demo", "huge", "tiny", 0, 5, 2, 5, 4, 1e-3)
    Traceback (most recent call last):
    ...
    ValueError: Preset.dataset must be one of ['paper', 'small', 'tiny'], got 'huge'
    """

    name: str
    dataset: str
    model: str
    pretrain_steps: int
    steps: int
    batch_size: int
    val_every: int
    val_objects: int
    lr: float
    # ((method, (pretrain_steps, steps)), ...) where a method's budget differs from the fields
    # above (a tuple, so that a Preset stays hashable)
    method_steps: tuple[tuple[str, tuple[int, int]], ...] = ()
    # the share of the warm-up during which f_theta's type probabilities are held uniform
    # (TrainConfig.uniform_types, the type schedule: DESIGN.md section 7)
    uniform_types: float = 0.0
    # (warm-up epochs, joint epochs): the step counts come from the training set's size at
    # the start of the run (TrainConfig.epochs); None: the step fields above
    epochs: tuple[float, float] | None = None

    def __post_init__(self):
        if not isinstance(self.name, str) or not self.name:
            raise ValueError(f"Preset.name must be a non-empty str, got {self.name!r}")
        if self.dataset not in DATASET_CONFIGS:
            raise ValueError(f"Preset.dataset must be one of {sorted(DATASET_CONFIGS)}, got "
                             f"{self.dataset!r}")
        if self.model not in MODEL_SIZES:
            raise ValueError(f"Preset.model must be one of {list(MODEL_SIZES)}, got "
                             f"{self.model!r}")
        check_positive_int(self.pretrain_steps, "Preset.pretrain_steps", minimum=0)
        for field in ("steps", "batch_size", "val_every", "val_objects"):
            check_positive_int(getattr(self, field), f"Preset.{field}")
        lr = self.lr
        if isinstance(lr, bool) or not isinstance(lr, numbers.Real) or not 0 < lr < math.inf:
            raise ValueError(f"Preset.lr must be a positive finite number, got {lr!r}")
        check_fraction(self.uniform_types, "Preset.uniform_types")
        if not isinstance(self.method_steps, tuple):
            raise ValueError("Preset.method_steps must be a tuple of (method, (pretrain_steps, "
                             f"steps)) pairs, got {self.method_steps!r}")
        for method, counts in self.method_steps:
            ok = isinstance(counts, tuple) and len(counts) == 2
            if not ok:
                raise ValueError(f"Preset.method_steps[{method!r}] must be (pretrain_steps, "
                                 f"steps), got {counts!r}")
            check_positive_int(counts[0], f"Preset.method_steps[{method!r}][0]", minimum=0)
            check_positive_int(counts[1], f"Preset.method_steps[{method!r}][1]")

    def steps_of(self, method: str) -> tuple[int, int]:
        """``(pretrain_steps, steps)`` of ``method`` in this preset (its equal-budget counts
        where the preset has them).

        >>> preset("reduced").steps_of("ours"), preset("reduced").steps_of("r2n2")
        ((5000, 2000), (0, 4700))
        >>> preset("tiny").steps_of("r2n2")
        (10, 20)
        """
        return dict(self.method_steps).get(method, (self.pretrain_steps, self.steps))


PRESETS: dict[str, Preset] = {
    "reduced": Preset("reduced", dataset="small", model="default",
                      pretrain_steps=PRETRAIN_STEPS, steps=2000, batch_size=4, val_every=250,
                      val_objects=65, lr=1e-3, method_steps=tuple(BUDGET_STEPS.items()),
                      uniform_types=UNIFORM_TYPES),
    "tiny": Preset("tiny", dataset="tiny", model="tiny", pretrain_steps=10, steps=20,
                   batch_size=2, val_every=10, val_objects=8, lr=1e-3),
    # the paper's scale (section 4, appendix A2; what it does not give: DESIGN.md section 7):
    # 224 x 224, 32^3, 56 x 56 rays of 64 samples; 12 joint epochs as its baselines, 2 warm-up
    # epochs, batch 8, Adam 1e-3, the type schedule; for --data shapenet:PATH and a GPU
    "paper": Preset("paper", dataset="paper", model="paper", pretrain_steps=1, steps=1,
                    batch_size=8, val_every=1000, val_objects=260, lr=1e-3,
                    uniform_types=UNIFORM_TYPES, epochs=(2.0, 12.0)),
}
PRESET_ALIASES: dict[str, str] = {"small": "reduced"}  # alias -> preset name


def preset_names() -> list[str]:
    """Every name :func:`preset` accepts (presets and aliases), sorted: the ``--config``
    choices of the command lines.

    >>> preset_names()
    ['paper', 'reduced', 'small', 'tiny']
    """
    return sorted({*PRESETS, *PRESET_ALIASES})


def preset(name: str | Preset) -> Preset:
    """The :class:`Preset` a name or alias means (a :class:`Preset` is returned as it is).

    >>> preset("small") is preset("reduced") is PRESETS["reduced"]
    True
    >>> preset("tiny").steps
    20
    >>> preset("huge")
    Traceback (most recent call last):
    ...
    ValueError: unknown config 'huge'; choose one of ['paper', 'reduced', 'small', 'tiny']
    """
    if isinstance(name, Preset):
        return name
    key = PRESET_ALIASES.get(name, name) if isinstance(name, str) else name
    if not isinstance(key, str) or key not in PRESETS:
        raise ValueError(f"unknown config {name!r}; choose one of {preset_names()}")
    return PRESETS[key]


def dataset_config(name: str | Preset | DatasetConfig) -> DatasetConfig:
    """The :class:`~mva_tutorial.data.DatasetConfig` a preset or dataset name means: the
    preset's dataset for a preset name or alias, else the dataset config of that name.

    >>> dataset_config("reduced").name, dataset_config("small").name
    ('small', 'small')
    >>> dataset_config("tiny") is dataset_config(preset("tiny"))
    True
    >>> dataset_config("huge")
    Traceback (most recent call last):
    ...
    ValueError: unknown config 'huge'; choose one of ['paper', 'reduced', 'small', 'tiny']
    """
    if isinstance(name, DatasetConfig):
        return name
    if isinstance(name, Preset):
        return DATASET_CONFIGS[name.dataset]
    if isinstance(name, str) and (name in PRESETS or name in PRESET_ALIASES):
        return DATASET_CONFIGS[preset(name).dataset]
    if isinstance(name, str) and name in DATASET_CONFIGS:
        return DATASET_CONFIGS[name]
    names = sorted({*preset_names(), *DATASET_CONFIGS})
    raise ValueError(f"unknown config {name!r}; choose one of {names}")


@dataclasses.dataclass
class TrainConfig:
    method: str = "ours"
    config: str = "reduced"
    steps: int = 2000  # joint steps
    pretrain_steps: int = 0  # warm-up steps of the per-pixel networks alone (before the joint)
    batch_size: int = 4
    n_views: int = 4  # views per object at validation
    train_views: tuple[int, int] = (4, 4)  # input views per step: K = 4 (paper section 4)
    n_novel: int = len(NOVEL_VIEWS)
    lr: float = 1e-3
    val_every: int = 250
    val_objects: int = 65
    seed: int = 0
    detach_coords: bool = True
    weights: dict | None = None  # loss term -> weight; None: the method's defaults
    types: tuple[str, ...] | None = None  # symmetry types f_theta predicts; None: the method's
    uniform_types: float = 0.0  # share of the warm-up with P held uniform (UNIFORM_TYPES)
    epochs: tuple[float | None, float | None] | None = None  # (warm-up, joint) epochs: steps
    # from the training set's size at the start of the run; None for a stage: its steps field
    precision: str = "fp32"  # fp32, bf16, fp16 or auto (mva_tutorial.training.mixed_precision)
    data: str = "procedural"  # or shapenet:PATH[:SYNSETS] (mva_tutorial.data.sources)
    workers: int = 0  # DataLoader worker processes (0: batches built in the training process)
    fast: bool = True  # the fast path (training.fast_path.fast_step); --no-fast: the plain one
    select: bool = True  # each stage ends with its best validated state (training.selection)

    @classmethod
    def from_preset(cls, name: str | Preset = "reduced", **overrides) -> TrainConfig:
        """The run a preset (name, alias or :class:`Preset`) describes, with ``overrides``
        (any other field, e.g. ``method``, ``seed``, ``steps``) applied; ``config`` is the
        preset's canonical name. The one expansion of a preset into a run.

        >>> c = TrainConfig.from_preset("small", method="dnp", steps=7)
        >>> c.config, c.method, c.steps, c.pretrain_steps, c.batch_size
        ('reduced', 'dnp', 7, 5550, 4)
        >>> TrainConfig.from_preset("tiny", config="reduced")
        Traceback (most recent call last):
        ...
        TypeError: from_preset takes the config from the preset; pass another preset name
        """
        if "config" in overrides:
            raise TypeError("from_preset takes the config from the preset; pass another preset "
                            "name")
        p = preset(name)
        pretrain_steps, steps = p.steps_of(overrides.get("method", cls.method))
        fields = dict(config=p.name, steps=steps, pretrain_steps=pretrain_steps,
                      batch_size=p.batch_size, lr=p.lr, val_every=p.val_every,
                      val_objects=p.val_objects, uniform_types=p.uniform_types,
                      epochs=p.epochs)
        if p.epochs is not None:  # a stage whose steps are given is not counted in epochs
            warm, joint = p.epochs
            fields["epochs"] = (None if "pretrain_steps" in overrides else warm,
                                None if "steps" in overrides else joint)
            if fields["epochs"] == (None, None):
                fields["epochs"] = None
        return cls(**{**fields, **overrides})


def uniform_type_steps(cfg: TrainConfig) -> int:
    """The warm-up steps of ``cfg`` with the type probabilities held uniform: the first
    ``round(cfg.uniform_types * cfg.pretrain_steps)``.

    >>> uniform_type_steps(TrainConfig.from_preset("reduced"))  # UNIFORM_TYPES of 5,000
    1500
    >>> uniform_type_steps(TrainConfig.from_preset("reduced", uniform_types=0))  # plain warm-up
    0
    """
    return int(round(check_fraction(cfg.uniform_types, "uniform_types") * cfg.pretrain_steps))


def check_train_views(views) -> tuple[int, int]:
    """``(lo, hi)``: each training step draws between ``lo`` and ``hi`` input views per object
    (the dataset has 5 input views); ``(4, 4)`` is the paper's protocol (section 4: K = 4).
    Accepts a pair or the command-line forms ``"4"`` and ``"1-5"``."""
    if isinstance(views, str):
        parts = views.split("-")
        try:
            views = tuple(int(p) for p in parts) * (2 if len(parts) == 1 else 1)
        except ValueError:
            views = None
    ok = (isinstance(views, (tuple, list)) and len(views) == 2
          and all(isinstance(v, int) and not isinstance(v, bool) for v in views)
          and 1 <= views[0] <= views[1] <= len(INPUT_VIEWS))
    if not ok:
        n = len(INPUT_VIEWS)
        raise ValueError(f"train views must be K or LO-HI with 1 <= LO <= HI <= {n} (the "
                         f"dataset's input views), e.g. 4 or 1-{n}; got {views!r}")
    return int(views[0]), int(views[1])


def cosine_schedule(steps: int):
    """The LambdaLR factor of every stage: cosine decay from 1 to 0.1 over ``steps``.

    >>> f = cosine_schedule(100)
    >>> f(0), round(f(50), 3), round(f(100), 3)
    (1.0, 0.55, 0.1)
    """
    return lambda s: 0.1 + 0.9 * 0.5 * (1 + math.cos(math.pi * min(s, steps) / max(1, steps)))


def check_model_fits_data(model_config, dataset_config) -> None:
    """``ValueError`` when the model's image size or grid is not the dataset's: caught before
    the first step, not at the evaluation."""
    pairs = (("image_size", dataset_config.image_size), ("resolution", dataset_config.grid))
    wrong = [f"{name} {getattr(model_config, name)} (the data's {value})" for name, value in pairs
             if getattr(model_config, name) != value]
    if wrong:
        raise ValueError(f"the model does not fit the {dataset_config.name} data: "
                         f"{', '.join(wrong)}; use a preset whose model and data agree")


def steps_per_epoch(n_train: int, batch_size: int, world: int = 1) -> int:
    """Whole batches in one pass over ``n_train`` objects on ``world`` processes (the last,
    incomplete batch is dropped); ``ValueError`` when not even one fits.

    >>> steps_per_epoch(1000, 8), steps_per_epoch(1000, 8, world=4)
    (125, 31)
    """
    per_epoch = n_train // (batch_size * world)
    if per_epoch == 0:
        raise ValueError(f"the training split has {n_train} objects, fewer than one batch of "
                         f"{batch_size} on each of {world} process(es) (incomplete batches are "
                         "dropped); lower --batch-size or use more objects")
    return per_epoch


def steps_from_epochs(cfg: TrainConfig, n_train: int, world: int = 1) -> TrainConfig:
    """``cfg`` with its step counts from its ``epochs`` ``(warm-up, joint)`` and ``n_train``
    training objects at ``cfg.batch_size`` on ``world`` processes; ``cfg`` as it is without.
    An entry None keeps that stage's step count (``--steps`` or ``--pretrain-steps`` given).

    >>> c = TrainConfig(batch_size=8, epochs=(2.0, 12.0))
    >>> steps_from_epochs(c, 1000).pretrain_steps, steps_from_epochs(c, 1000).steps
    (250, 1500)
    >>> steps_from_epochs(TrainConfig(batch_size=8, steps=2, epochs=(2.0, None)), 1000).steps
    2
    """
    per_epoch = steps_per_epoch(n_train, cfg.batch_size, world)
    if cfg.epochs is None:
        return cfg
    warm, joint = cfg.epochs
    if (warm is not None and warm < 0) or (joint is not None and joint <= 0):
        raise ValueError(f"epochs must be (warm-up >= 0, joint > 0), got {cfg.epochs}")
    return dataclasses.replace(
        cfg, pretrain_steps=cfg.pretrain_steps if warm is None else round(warm * per_epoch),
        steps=cfg.steps if joint is None else max(1, round(joint * per_epoch)))
