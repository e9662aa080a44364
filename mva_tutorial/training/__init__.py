"""Training: the presets, :class:`~.run_config.TrainConfig` and the resolved
:class:`~.run_config.RunConfig` (:mod:`.run_config`), step counts and schedules
(:mod:`.schedules`), the one training loop (:class:`~.trainer.Trainer`), a run's state
(:mod:`.run_state`), the command line's stages on it and the type schedule
(:mod:`.train_step`), the run and its command line (:mod:`.train`, ``mva-tutorial
train``), selection on validation (:mod:`.selection`, :mod:`.validation`), resume files
(:mod:`.resume_state`), what a run recorded (:mod:`.run_records`), the speed options
(:mod:`.fast_path`, :mod:`.mixed_precision`), the plan before a run (:mod:`.plan`) and the
small live trainings of the notebooks (:mod:`.live_training`).
"""

from ..namespace import lazy_exports

# the modules whose public names (their __all__) this package's namespace holds
_MODULES = ("fast_path", "live_training", "mixed_precision", "plan", "resume_state", "run_config",
            "run_records", "run_state", "schedules", "selection", "train", "train_step",
            "trainer", "validation")

__getattr__, __dir__ = lazy_exports(__name__, _MODULES)
