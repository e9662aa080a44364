"""Training: the presets and :class:`~.run_config.TrainConfig` (:mod:`.run_config`), a run's
state (:mod:`.run_state`), one optimiser step and the type schedule (:mod:`.train_step`), the
loop and its command line (:mod:`.train`, ``mva-tutorial train``), selection on validation
(:mod:`.selection`, :mod:`.validation`), resume files (:mod:`.resume_state`), what a run
recorded (:mod:`.run_records`), the speed options (:mod:`.fast_path`,
:mod:`.mixed_precision`), the plan before a run (:mod:`.plan`) and the small live trainings
of the notebooks (:mod:`.live_training`).
"""
