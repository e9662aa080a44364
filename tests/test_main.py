"""Tests for mva_tutorial.__main__: ``python -m mva_tutorial [status|selfcheck|reproduce]``.

``reproduce`` is run with the small dataset and the evaluation replaced by the tiny dataset and
a stub (the real evaluation is tested in test_evaluate.py), so that the test checks the main
job's own work: its three stages, their order and ``summary.json``.
"""

from __future__ import annotations

import json

import pytest

from mva_tutorial import __main__ as M
from mva_tutorial import __version__, data
from mva_tutorial.evaluation import evaluate


def test_selfcheck_passes_and_reports_its_measurements(capsys):
    assert M.main(["selfcheck"]) == 0
    out = capsys.readouterr().out
    assert "self-check passed" in out
    res = M.selfcheck(verbose=False)
    assert res["nocs_in_occupied_cells"] > 0.95
    assert res["coord_loss_on_orbit"] < 1e-9 and res["splat_vs_adjoint_max_err"] < 1e-5


def test_status_names_the_renderer_datasets_and_checkpoints(capsys):
    data.ensure_dataset("tiny")
    info = M.status()
    assert info["version"] == __version__
    assert info["renderer"] in ("egl", "osmesa"), info["renderer"]
    assert set(info["datasets"]) == set(data.CONFIGS)
    assert {"train", "val", "test"} <= set(info["datasets"]["tiny"])
    assert isinstance(info["checkpoints"], list)
    assert M.main([]) == 0  # status is the default
    printed = capsys.readouterr().out
    assert "renderer" in printed and "datasets" in printed


def test_reproduce_runs_its_three_stages_and_writes_the_summary(tmp_path, monkeypatch, capsys):
    tiny_root = data.ensure_dataset("tiny")
    calls = []
    from mva_tutorial.data import sources

    monkeypatch.setattr(sources, "prepare_data",
                        lambda source, name, **kw: calls.append(name) or tiny_root)

    def fake_tables(out_dir, train=False, **kw):
        calls.append(("tables", str(out_dir), train, kw))
        return {"evaluated": ["ours"], "mean_iou": {"ours": {"4": 0.5}}}

    monkeypatch.setattr(evaluate, "reproduce_tables", fake_tables)
    out = tmp_path / "results"
    assert M.main(["reproduce", "--out", str(out)]) == 0
    assert calls == ["small", ("tables", str(out), False,
                               {"config": "reduced", "train_config": "reduced",
                                "checkpoints": None, "data": "procedural"})]
    summary = json.loads((out / "summary.json").read_text())
    assert summary["objects"] == len(data.load_manifest(tiny_root)["objects"])
    assert summary["evaluated"] == {"evaluated": ["ours"], "mean_iou": {"ours": {"4": 0.5}}}
    assert summary["dataset"] == tiny_root.name  # no absolute path of this machine
    assert summary["selfcheck"]["nocs_in_occupied_cells"] > 0.95
    printed = capsys.readouterr().out
    assert printed.index("[1/3]") < printed.index("[2/3]") < printed.index("[3/3]")


def test_unknown_subcommand_is_an_argparse_error(capsys):
    with pytest.raises(SystemExit) as exc:
        M.main(["nope"])
    assert exc.value.code == 2 and "invalid choice" in capsys.readouterr().err


def test_reproduce_refuses_an_unwritable_out_in_one_line(capsys):
    assert M.main(["reproduce", "--out", "/proc/x"]) == 2
    err = capsys.readouterr().err
    assert "cannot write the results to --out /proc/x" in err and "Traceback" not in err


def test_reproduce_without_any_checkpoint_exits_non_zero(tmp_path, monkeypatch, capsys):
    tiny_root = data.ensure_dataset("tiny")
    monkeypatch.setattr(data, "ensure_dataset", lambda name: tiny_root)
    monkeypatch.setattr(evaluate, "reproduce_tables",
                        lambda out_dir, train=False, **kw: {"evaluated": [], "missing": ["ours"]})
    assert M.main(["reproduce", "--out", str(tmp_path / "r")]) == 1
    assert "nothing was evaluated" in capsys.readouterr().err


def test_reproduce_config_names_the_preset_and_its_data(tmp_path, monkeypatch, capsys):
    tiny_root = data.ensure_dataset("tiny")
    calls = []
    from mva_tutorial.data import sources

    monkeypatch.setattr(sources, "prepare_data",
                        lambda source, name, **kw: calls.append(name) or tiny_root)
    monkeypatch.setattr(evaluate, "reproduce_tables",
                        lambda out_dir, train=False, **kw: calls.append(kw) or
                        {"evaluated": ["ours"]})
    out = str(tmp_path / "r")
    assert M.main(["reproduce", "--out", out, "--config", "tiny", "--checkpoints", "ck"]) == 0
    assert calls == ["tiny", {"config": "tiny", "train_config": "tiny", "checkpoints": "ck",
                              "data": "procedural"}]
    calls.clear()
    assert M.main(["reproduce", "--out", out, "--config", "small"]) == 0  # the alias
    assert calls[0] == "small" and calls[1]["train_config"] == "reduced"
    assert M.main(["reproduce", "--out", out, "--config", "tiny", "--train"]) == 2
    assert "needs --checkpoints" in capsys.readouterr().err


def test_a_full_disk_during_reproduce_is_one_line_and_exit_2(tmp_path, monkeypatch, capsys):
    """reproduce writes through evaluate's atomic writes (a full disk there is
    tests/test_evaluate.py's test); its own summary on a filled tmpfs is the same one line."""
    from _full_disk import full_tmpfs, last_line

    tiny_root = data.ensure_dataset("tiny")
    monkeypatch.setattr(data, "ensure_dataset", lambda name: tiny_root)
    monkeypatch.setattr(evaluate, "reproduce_tables",
                        lambda out_dir, train=False, **kw: {"evaluated": ["ours"]})
    with full_tmpfs(tmp_path) as full:
        (full / "results").mkdir()
        assert M.main(["reproduce", "--out", str(full / "results")]) == 2
        err = capsys.readouterr().err
        assert "Traceback" not in err
        assert last_line(err) == ("mva_tutorial reproduce: error: no space left on "
                                  f"{full} while writing {full / 'results' / 'summary.json'}")
