"""Training: the presets, :class:`~.run_config.TrainConfig` and the resolved
:class:`~.run_config.RunConfig` (:mod:`.run_config`), step counts and schedules
(:mod:`.schedules`), a run's state (:mod:`.run_state`), one optimiser step and the type
schedule (:mod:`.train_step`), the loop and its command line (:mod:`.train`, ``mva-tutorial
train``), selection on validation (:mod:`.selection`, :mod:`.validation`), resume files
(:mod:`.resume_state`), what a run recorded (:mod:`.run_records`), the speed options
(:mod:`.fast_path`, :mod:`.mixed_precision`), the plan before a run (:mod:`.plan`) and the
small live trainings of the notebooks (:mod:`.live_training`).
"""

from ..namespace import lazy_exports

_NAMES = {  # name -> the module of this package that defines it (a function named
    # as its module, train.train, stays in the module: the name means the module here)
    "ThreadTuner": "fast_path", "check_batch": "fast_path", "fast_step": "fast_path",
    "Refiner": "live_training", "ground_truth_volumes": "live_training",
    "raw_splat_iou": "live_training", "refined_iou": "live_training",
    "train_refinement": "live_training", "train_renderer": "live_training",
    "DTYPES": "mixed_precision", "PRECISIONS": "mixed_precision", "autocast": "mixed_precision",
    "backward_and_step": "mixed_precision", "grad_scaler": "mixed_precision",
    "resolve_precision": "mixed_precision",
    "BYTES_PER_PARAMETER": "plan", "allocation_peak": "plan", "format_plan": "plan",
    "measure_step_memory": "plan", "plan_run": "plan", "saved_tensor_bytes": "plan",
    "BatchStream": "resume_state", "RESUMABLE_CHANGES": "resume_state",
    "config_difference": "resume_state", "rng_state": "resume_state",
    "set_rng_state": "resume_state",
    "BUDGET_STEPS": "run_config", "PRESETS": "run_config", "PRESET_ALIASES": "run_config",
    "PRETRAIN_STEPS": "run_config", "Preset": "run_config", "TrainConfig": "run_config",
    "RunConfig": "run_config", "UNIFORM_TYPES": "run_config", "check_fraction": "run_config",
    "check_model_fits_data": "run_config", "check_train_views": "run_config",
    "dataset_config": "run_config", "preset": "run_config", "preset_names": "run_config",
    "resolve_run": "run_config",
    "cosine_schedule": "schedules", "steps_from_epochs": "schedules",
    "steps_per_epoch": "schedules", "uniform_type_steps": "schedules",
    "records_markdown": "run_records", "run_record": "run_records",
    "RunState": "run_state", "Stages": "run_state", "dist_info": "run_state",
    "endless_batches": "run_state", "first_views": "run_state", "setup_run": "run_state",
    "to_device": "run_state",
    "BestState": "selection", "joint_score": "selection", "warmup_score": "selection",
    "finish_run": "train", "run_steps": "train",
    "type_schedule": "train_step",
    "validate": "validation", "validate_warmup": "validation",
}

__getattr__, __dir__ = lazy_exports(__name__, _NAMES)
