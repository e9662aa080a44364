"""What a training run is: :class:`TrainConfig` (one run's settings), the named presets
(:class:`Preset`, :data:`PRESETS`: ``reduced``, the shipped CPU recipe, ``tiny``, a
seconds-long smoke run, and ``paper``) and :class:`RunConfig`, a run resolved into its dataset
config and model config. :mod:`mva_tutorial.training.train` runs them.

The config tree: a :class:`Preset` holds its :class:`~mva_tutorial.data.DatasetConfig` (the
grid resolution and image size) and a model size; :meth:`RunConfig.from_preset` resolves a
preset name once, at the command line, into ``RunConfig(train, data, model)``, and everything
after it takes these objects, never the name. :func:`preset` resolves a name or alias
(``small`` is ``reduced``) and :func:`dataset_config` gives the dataset a preset or dataset
name means, so ``--config small``, ``--config reduced`` and ``--config tiny`` name the same
data in ``train``, ``evaluate`` and ``data``.
"""

from __future__ import annotations

import dataclasses
import math
import numbers
import types
from collections.abc import Mapping

from ..data.config import CONFIGS as DATASET_CONFIGS
from ..data.config import INPUT_VIEWS, NOVEL_VIEWS, DatasetConfig
from ..data.sources import parse_data
from ..models.methods import MODEL_SIZES, resolve_method
from ..ops.input_checks import check_positive_int

__all__ = ["BUDGET_STEPS", "check_fraction", "check_model_fits_data", "check_train_views",
           "dataset_config", "Preset", "preset", "PRESET_ALIASES", "preset_names", "PRESETS",
           "PRETRAIN_STEPS", "resolve_run", "RunConfig", "TrainConfig", "UNIFORM_TYPES"]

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

    ``dataset`` is the :class:`~mva_tutorial.data.DatasetConfig` the run trains on (a name of
    the dataset configs, ``"tiny"``, ``"small"`` or ``"paper"``, is taken as that config): its
    ``grid`` and ``image_size`` are the run's, the model's follow them (:class:`RunConfig`).
    ``model`` is the size :func:`mva_tutorial.models.methods.model_config` takes (``"default"``,
    ``"tiny"`` or ``"paper"``).

    >>> p = Preset("demo", "tiny", "tiny", 0, 5, 2, 5, 4, 1e-3)
    >>> p.steps, p.dataset.name, p.dataset.grid
    (5, 'tiny', 16)
    >>> Preset("demo", "huge", "tiny", 0, 5, 2, 5, 4, 1e-3)  # doctest: +ELLIPSIS
    Traceback (most recent call last):
    ...
    ValueError: Preset.dataset must be a DatasetConfig or one of [...], got 'huge'
    """

    name: str
    dataset: DatasetConfig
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
        if isinstance(self.dataset, str) and self.dataset in DATASET_CONFIGS:
            object.__setattr__(self, "dataset", DATASET_CONFIGS[self.dataset])  # frozen
        if not isinstance(self.dataset, DatasetConfig):
            raise ValueError(f"Preset.dataset must be a DatasetConfig or one of "
                             f"{sorted(DATASET_CONFIGS)}, got {self.dataset!r}")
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
    "reduced": Preset("reduced", dataset=DATASET_CONFIGS["small"], model="default",
                      pretrain_steps=PRETRAIN_STEPS, steps=2000, batch_size=4, val_every=250,
                      val_objects=65, lr=1e-3, method_steps=tuple(BUDGET_STEPS.items()),
                      uniform_types=UNIFORM_TYPES),
    "tiny": Preset("tiny", dataset=DATASET_CONFIGS["tiny"], model="tiny", pretrain_steps=10,
                   steps=20, batch_size=2, val_every=10, val_objects=8, lr=1e-3),
    # the paper's scale (section 4, appendix A2; what it does not give: DESIGN.md section 7):
    # 224 x 224, 32^3, 56 x 56 rays of 64 samples; 12 joint epochs as its baselines, 2 warm-up
    # epochs, batch 8, Adam 1e-3, the type schedule; for --data shapenet:PATH and a GPU
    "paper": Preset("paper", dataset=DATASET_CONFIGS["paper"], model="paper", pretrain_steps=1,
                    steps=1, batch_size=8, val_every=1000, val_objects=260, lr=1e-3,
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
        return name.dataset
    if isinstance(name, str) and (name in PRESETS or name in PRESET_ALIASES):
        return preset(name).dataset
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
    train_views: tuple[int, int] = (4, 4)  # input views per step: K = 4 (paper section 4); a
    # command line's "K" or "LO-HI" until resolve_run parses it (check_train_views)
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


@dataclasses.dataclass(frozen=True)
class RunConfig:
    """One run resolved into objects, the tree :func:`~mva_tutorial.training.run_state.setup_run`
    builds from without resolving a name again.

    - ``train``: its :class:`TrainConfig`, checked and completed (the preset's canonical name,
      the method's loss weights, the parsed ``--data``, the checked ``train_views``);
    - ``data``: the :class:`~mva_tutorial.data.DatasetConfig` it trains on, the one place of
      the run's grid resolution (``data.grid``) and image size;
    - ``model``: the method's model config (``ModelConfig``, ``DnPConfig`` or ``R2N2Config``),
      whose ``resolution`` and ``image_size`` are the data's; a config that disagrees is
      refused here (``ValueError``), before anything is built.

    Built once: by :meth:`from_preset` at the command line, or by :func:`resolve_run` from a
    :class:`TrainConfig`.

    >>> run = RunConfig.from_preset("tiny", method="ours")
    >>> run.data.grid, run.model.resolution, run.model.image_size, run.train.config
    (16, 16, 32, 'tiny')
    """

    train: TrainConfig
    data: DatasetConfig
    model: object

    def __post_init__(self):
        check_model_fits_data(self.model, self.data)

    @classmethod
    def from_preset(cls, name: str | Preset = "reduced", **overrides) -> RunConfig:
        """The resolved run of a preset (name, alias or :class:`Preset`) with ``overrides``
        (fields of :class:`TrainConfig`): :meth:`TrainConfig.from_preset`, then
        :func:`resolve_run`."""
        p = preset(name)
        return resolve_run(TrainConfig.from_preset(p, **overrides), p)


def resolve_run(cfg: TrainConfig, run_preset: Preset | None = None) -> RunConfig:
    """``cfg`` checked and resolved into a :class:`RunConfig`: its preset's dataset config, and
    the method's model config at the preset's size with the data's grid and image size and
    ``cfg``'s ``types`` and ``detach_coords``. ``ValueError`` names what is wrong: an unknown
    method or preset, negative steps, an option the method does not have, a malformed
    ``--data`` or ``--train-views``. ``run_preset``: the :class:`Preset` ``cfg`` was expanded
    from (default: the one ``cfg.config`` names).
    """
    if cfg.steps < 0 or cfg.pretrain_steps < 0:
        raise ValueError(f"steps and pretrain_steps must be >= 0, got {cfg.steps} and "
                         f"{cfg.pretrain_steps}")
    check_fraction(cfg.uniform_types, "uniform_types (--uniform-types)")
    check_positive_int(cfg.workers, "workers (--workers)", minimum=0)
    check_positive_int(cfg.batch_size, "batch_size (--batch-size)")
    check_positive_int(cfg.val_every, "val_every (--val-every)")
    p = preset(cfg.config) if run_preset is None else run_preset  # ValueError naming presets
    data = p.dataset
    # the method's loss weights and model config, the data's grid and image size (ValueError
    # for an unknown method or an option it does not have)
    weights, model = resolve_method(cfg.method, p.model, cfg.weights, cfg.detach_coords,
                                    cfg.types, image_size=data.image_size,
                                    resolution=data.grid)
    cfg = dataclasses.replace(
        cfg, config=p.name,  # an alias (small) logs as its preset
        data=str(parse_data(cfg.data)),  # ValueError: a bad --data
        weights=weights, train_views=check_train_views(cfg.train_views))
    return RunConfig(train=cfg, data=data, model=model)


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


def check_model_fits_data(model_config, dataset_config) -> None:
    """``ValueError`` when the model's image size or grid is not the dataset's: caught before
    the first step, not at the evaluation."""
    pairs = (("image_size", dataset_config.image_size), ("resolution", dataset_config.grid))
    wrong = [f"{name} {getattr(model_config, name)} (the data's {value})" for name, value in pairs
             if getattr(model_config, name) != value]
    if wrong:
        raise ValueError(f"the model does not fit the {dataset_config.name} data: "
                         f"{', '.join(wrong)}; use a preset whose model and data agree")


