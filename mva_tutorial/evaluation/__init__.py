"""The measurement of an evaluation, below the job :mod:`mva_tutorial.evaluation.evaluate` (which
loads or retrains the checkpoints and runs the command line). One direction, each module importing
only those above it in this list:

- :mod:`.scoring`  per-object IoU / L1 x100 / PSNR / SSIM of a batch, a model, several models
  with each number of views (:func:`evaluate_model`, :func:`evaluate_methods`)
- :mod:`.workers`  :func:`evaluate_methods` over worker processes (both CPU cores)
- :mod:`.results`  :class:`EvaluationResults` and :func:`write_results` (the CSVs,
  ``tables.md``, the plots)
- :mod:`.split`    :func:`evaluate_split`: every model on a split, with the view-order test
"""

from ..namespace import lazy_exports
from .results import EvaluationResults, write_results
from .scoring import DEFAULT_VIEWS, batch_metrics, evaluate_methods, evaluate_model
from .split import evaluate_split
from .workers import evaluate_methods_parallel, split_batches

__all__ = ["DEFAULT_VIEWS", "EvaluationResults", "batch_metrics", "evaluate_methods",
           "evaluate_methods_parallel", "evaluate_model", "evaluate_split", "split_batches",
           "write_results"]

_NAMES = {  # name -> the module of this package that defines it (a function named
    # as its module, train.train, stays in the module: the name means the module here)
    "ABLATION": "ablation", "ablation_markdown": "ablation", "symmetry_ablation": "ablation",
    "axis_errors": "analysis", "plot_single_view_lifts": "analysis", "plot_sym_pred": "analysis",
    "plot_type_maps": "analysis", "predict_types": "analysis", "single_view_lift": "analysis",
    "type_costs": "analysis", "type_shares": "analysis",
    "THRESHOLDS": "ceiling", "closure_ground_truth_volumes": "ceiling", "fit_refiner": "ceiling",
    "model_volumes": "ceiling", "noisy_ground_truth_volumes": "ceiling",
    "threshold_ious": "ceiling",
    "BASELINES": "claims", "Claim": "claims", "SINGLED_OUT": "claims", "STATED": "claims",
    "claims_markdown": "claims", "paper_claims": "claims",
    "DEFAULT_METHODS": "evaluate", "load_models": "evaluate", "reproduce_tables": "evaluate",
    "METHODS": "paper_numbers", "NOTE": "paper_numbers", "PAPER_IOU": "paper_numbers",
    "PAPER_L1": "paper_numbers", "PAPER_NAMES": "paper_numbers", "PAPER_SOURCE": "paper_numbers",
    "PAPER_TABLES": "paper_numbers", "paper_ranking": "paper_numbers",
    "closest_coordinate_matches": "representation", "closure_distance": "representation",
    "closure_distance_reference": "representation", "input_saliency": "representation",
    "plot_coordinate_matches": "representation", "plot_saliency": "representation",
    "predicted_coordinates": "representation", "region_gradient": "representation",
    "region_mask": "representation", "top_pixels": "representation",
    "METRIC_FILES": "results", "THRESHOLD_NOTE": "results",
    "check_compatible": "scoring", "format_means": "scoring",
    "COLUMNS": "tables", "METRIC_HEADERS": "tables", "category_means": "tables",
    "lookup": "tables", "markdown_table": "tables", "mean_by_views": "tables",
    "metric_rows": "tables", "order_table": "tables", "plot_view_curves": "tables",
    "read_rows": "tables", "report_markdown": "tables", "save_figure": "tables",
    "views_table": "tables", "write_order": "tables", "write_rows": "tables",
    "TypeReport": "type_report", "checkpoint_spurious_weight": "type_report",
    "committed_costs": "type_report", "cont_share_by_radius": "type_report",
    "encode_types": "type_report", "format_report": "type_report",
    "plot_share_history": "type_report", "plot_type_rows": "type_report",
    "report_checkpoint": "type_report", "share_history": "type_report",

    "order_sensitivity": "view_order", "view_orders": "view_order",
}

__getattr__, __dir__ = lazy_exports(__name__, _NAMES)
