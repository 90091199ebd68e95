"""Sweeps: sweep files, grid queueing, resume after a kill, concurrent workers, failures, the Table 1 report."""

from __future__ import annotations

import os
import re
import signal
import subprocess
import sys
import threading
import time
from pathlib import Path

import numpy as np
import optuna
import pytest
import yaml
from optuna.distributions import CategoricalDistribution
from optuna.trial import TrialState

from hykey_lit.commands.sweep import main as sweep_main
from hykey_lit.sweep import SweepSpecError, enqueue_grid, load_spec, open_study
from hykey_lit.sweep.report import latex_table, markdown_table, table_rows, write_report
from hykey_lit.sweep.study import cell_of, encode_params, enqueue_start, trials_by_state
from hykey_lit.sweep.trial_config import parse_sets, set_dotted, trial_config

REPO = Path(__file__).resolve().parents[1]
GRID_2X2 = [{"name": "noRP-noEPI", "set": {"model.weights": {"rp": 0.0, "epi": 0.0}}},
            {"name": "RP-noEPI", "set": {"model.weights": {"rp": 1.0, "epi": 0.0}}},
            {"name": "noRP-EPI", "set": {"model.weights": {"rp": 0.0, "epi": 0.25}}},
            {"name": "RP-EPI", "set": {"model.weights": {"rp": 1.0, "epi": 0.25}}}]


def write_sweep(tmp_path: Path, tiny_data: dict, grid: list[dict] | None = None, storage: str | None = None,
                name: str = "grid", epochs: int = 1, grace: int = 3, **extra: object) -> Path:
    spec = {
        "name": name, "kind": "ablation", "base": "tiny", "metric": "val/score",
        "storage": storage or f"sqlite:///{tmp_path / 'study.db'}", "runs_dir": str(tmp_path / "runs"),
        "heartbeat": {"interval": 1, "grace": grace},
        "fixed": {"data.robotic_root": str(tiny_data["robotic"]), "data.invivo_root": str(tiny_data["invivo"]),
                  "trainer.max_epochs": epochs},
        **({"grid": grid if grid is not None else GRID_2X2} if "search" not in extra else {}),
        **extra,
    }
    path = tmp_path / f"{name}.yaml"
    path.write_text(yaml.safe_dump(spec))
    return path


def complete_by_cell(study: optuna.Study) -> dict[str, list[int]]:
    out: dict[str, list[int]] = {}
    for t in study.get_trials(states=(TrialState.COMPLETE,)):
        out.setdefault(cell_of(t), []).append(t.number)
    return out


def sweep_process(*args: str) -> subprocess.Popen:
    return subprocess.Popen([sys.executable, "-m", "hykey_lit.sweep", *args], cwd=REPO,
                            env={**os.environ, "WANDB_MODE": "offline"}, stdout=subprocess.DEVNULL,
                            stderr=subprocess.DEVNULL)


# -- sweep files and configs --------------------------------------------------------------------------------
def test_shipped_loss_ablation_is_the_papers_table_1() -> None:
    spec = load_spec(REPO / "ablations" / "loss_terms.yaml")
    cells = [c for c in spec.cells if c.replicate == 0]
    assert len(cells) == 10 and spec.replicates == 3 and spec.trials == 30 and spec.compare_to == "HyKey"
    # the paper's Table 1, row by row: which of pk, rp, rel, desc, epi are on
    table = ["..xx.", "x.xx.", ".xxx.", "..xxx", "xx.x.", "xxxx.", "x.xxx", ".xxxx", "xxxx.", "xxxxx"]
    for cell, row in zip(cells, table):
        config = trial_config(spec, "demo", cell.overrides)
        weights, warmup = config["model"]["weights"], config["model"].get("epi_warmup_epochs", 5)
        on = "".join("x" if weights[t] > 0 and (t != "epi" or warmup is not None) else "."
                     for t in ("pk", "rp", "rel", "desc", "epi"))
        assert on == row, cell.name
    assert trial_config(spec, "demo", {})["trainer"]["max_epochs"] == 6  # the file's demo scale
    assert trial_config(spec, "paper", {})["trainer"]["max_epochs"] == 20


def test_shipped_schedule_and_search_files_load() -> None:
    schedule = load_spec(REPO / "ablations" / "epi_warmup.yaml")
    warmups = [c.overrides.get("model.epi_warmup_epochs", "x") for c in schedule.cells if c.replicate == 0]
    assert warmups == [0, 1, 2, 5, 10, None, None] and schedule.replicates == 3
    assert schedule.cells[-1].then == {"model.epi_warmup_epochs": 0, "model.weights.epi": 0.1}
    search = load_spec(REPO / "sweeps" / "loss_weights.yaml")
    assert not search.is_grid and search.pruner["type"] == "median"
    assert {p.key for p in search.params} >= {"model.lr", "model.weights.epi"}
    recipe = load_spec(REPO / "sweeps" / "demo_recipe.yaml")
    assert recipe.base == "demo" and recipe.trial_minutes == 10 and recipe.fixed["test"] is False
    config = trial_config(recipe, None, {"model.network.init_args.channels": [16, 32, 64]})
    assert config["trainer"]["max_time"] == "00:00:10:00" and config["test"] is False
    claims = load_spec(REPO / "ablations" / "demo_claims.yaml")
    assert [c.name for c in claims.cells if c.replicate == 0] == ["hykey", "hykey-noPE", "rgb", "alike-rgb",
                                                                  "hs-alike", "superpoint-rgb"]
    # HS-ALIKE is the ALIKE-style RGB cell's network on the 16 bands: only the input differs
    alike, hs_alike = claims.cell("alike-rgb").overrides, claims.cell("hs-alike").overrides
    assert alike["model.input"] == "rgb" and "model.input" not in hs_alike
    assert alike["model.network"] == hs_alike["model.network"]
    assert claims.replicates == 3 and claims.compare_to == "hykey" and len(claims.report_metrics) == 7
    heads = load_spec(REPO / "ablations" / "head_resolution.yaml")
    networks = {c.name: trial_config(heads, None, c.overrides)["model"]["network"]["init_args"]
                for c in heads.cells if c.replicate == 0}
    assert [n.get("full_resolution") for n in networks.values()] == [False, False, True, True, True]  # the demo's
    assert [n.get("refine_radius") for n in networks.values()] == [0, 0, 0, 0, 2]  # the demo's default refines
    assert trial_config(heads, None, heads.cell("full-res-rp3").overrides)["model"]["weights"]["desc"] == 2.02
    assert networks["pixel-centres"]["upsample"] == "pixel-centres" and heads.compare_to == "paper-head"
    assert [m.higher_is_better for m in heads.report_metrics][-1] is False  # Loc@3 px ranks its lowest first


def test_shipped_spectral_input_ablation_builds_every_cell(tiny_data: dict) -> None:
    from hykey_lit.sweep.preflight import config_problems

    spec = load_spec(REPO / "ablations" / "spectral_input.yaml")
    cells = [c for c in spec.cells if c.replicate == 0]
    assert [c.name for c in cells] == ["hsi", "rgb", "mean", "bands8", "alike-rgb", "superpoint-rgb"]
    assert spec.compare_to == "hsi" and spec.replicates == 3
    inputs = [trial_config(spec, "demo", c.overrides)["model"]["input"] for c in cells]
    assert inputs == ["hsi", "rgb", "mean", "bands=0,2,4,6,8,10,12,14", "rgb", "rgb"]
    sets = {"data.robotic_root": str(tiny_data["robotic"]), "data.invivo_root": str(tiny_data["invivo"])}
    assert config_problems(spec.expanded(1), "tiny", sets) == []
    bad = spec.expanded(1, ["hsi"])
    assert "model.input 'grey'" in config_problems(bad, "tiny", {**sets, "model.input": "grey"})[0]


def test_bad_sweep_files_name_the_file_and_the_key(tmp_path: Path) -> None:
    cases = {
        "a: [": "not valid YAML",
        "name: x\nbase: tiny\nmetric: val/score\n": "exactly one of 'grid'",
        "name: x\nbase: tiny\nmetric: val/score\ngrid: [{name: a}, {name: a}]\n": "repeated: ['a']",
        "name: x\nbase: huge\nmetric: val/score\ngrid: [{name: a}]\n": "base 'huge'",
        "name: x\nbase: tiny\nmetric: loss\ngrid: [{name: a}]\n": "metric 'loss'",
        "name: x\nbase: tiny\nmetric: val/score\ngrid: [{name: a}]\ntypo: 1\n": "unknown keys ['typo']",
        "name: x\nbase: tiny\nmetric: val/score\nsearch: {model.lr: {type: float, low: 1, high: 0}}\n": "low < high",
    }
    for i, (text, message) in enumerate(cases.items()):
        path = tmp_path / f"bad{i}.yaml"
        path.write_text(text)
        with pytest.raises(SweepSpecError, match=re.escape(message)) as info:
            load_spec(path)
        assert str(path) in str(info.value)


def test_overrides_merge_in_order(tmp_path: Path, tiny_data: dict) -> None:
    config: dict = {"model": {"weights": {"pk": 0.5, "rp": 1.0}}}
    set_dotted(config, "model.weights", {"rp": 0.0})
    set_dotted(config, "model.network.init_args.dim", 4)
    assert config["model"]["weights"] == {"pk": 0.5, "rp": 0.0} and config["model"]["network"]["init_args"]["dim"] == 4
    # the same class merges its arguments; another class replaces the mapping (HyKeyNet's are not HSAlikeNet's)
    config["model"]["network"] = {"class_path": "hykey_lit.HyKeyNet", "init_args": {"dim": 4, "full_resolution": True}}
    set_dotted(config, "model.network", {"class_path": "hykey_lit.HyKeyNet", "init_args": {"dim": 8}})
    assert config["model"]["network"]["init_args"] == {"dim": 8, "full_resolution": True}
    set_dotted(config, "model.network", {"class_path": "hykey_lit.models.HSAlikeNet", "init_args": {"dim": 16}})
    assert config["model"]["network"] == {"class_path": "hykey_lit.models.HSAlikeNet", "init_args": {"dim": 16}}
    spec = load_spec(write_sweep(tmp_path, tiny_data))
    config = trial_config(spec, None, {"trainer.max_epochs": 3}, parse_sets(["trainer.max_epochs=4", "model.lr=0.01"]))
    assert config["trainer"]["max_epochs"] == 4 and config["model"]["lr"] == 0.01  # --set wins
    assert config["model"]["network"]["init_args"]["dim"] == 8  # from the tiny base config
    with pytest.raises(ValueError, match="KEY=VALUE"):
        parse_sets(["trainer.max_epochs"])


def test_enqueue_is_idempotent(tmp_path: Path, tiny_data: dict) -> None:
    spec = load_spec(write_sweep(tmp_path, tiny_data))
    study = open_study(spec)
    assert len(enqueue_grid(study, spec)) == 4
    assert enqueue_grid(study, spec) == [] and len(study.trials) == 4
    assert open_study(spec).study_name == "grid-tiny"


def test_concurrent_workers_never_claim_the_same_queued_trial(tmp_path: Path, tiny_data: dict) -> None:
    # Each thread opens the study through its own storage (own connections), as separate workers do. Without
    # BEGIN IMMEDIATE on SQLite, this claims a dozen or more of the 60 trials twice (measured: 14 to 20).
    spec = load_spec(write_sweep(tmp_path, tiny_data))
    workers, asks = 4, 15
    study = open_study(spec)
    for i in range(workers * asks):
        study.enqueue_trial({"cell": GRID_2X2[i % 4]["name"], "i": i})
    studies = [open_study(spec) for _ in range(workers)]
    start, claimed = threading.Barrier(workers), []

    def claim(worker: optuna.Study) -> None:
        start.wait()
        claimed.extend(worker.ask().number for _ in range(asks))

    threads = [threading.Thread(target=claim, args=(s,)) for s in studies]
    for t in threads:
        t.start()
    for t in threads:
        t.join()
    assert sorted(claimed) == list(range(workers * asks))  # every queued trial exactly once, none created
    assert trials_by_state(study) == {"RUNNING": workers * asks}


# -- running ----------------------------------------------------------------------------------------------
@pytest.mark.slow
def test_grid_completes_with_one_offline_wandb_run_per_trial(tmp_path: Path, tiny_data: dict) -> None:
    path = write_sweep(tmp_path, tiny_data)
    assert sweep_main(["run", str(path)]) == 0
    spec = load_spec(path)
    study = open_study(spec)
    done = complete_by_cell(study)
    assert sorted(done) == sorted(c["name"] for c in GRID_2X2) and all(len(v) == 1 for v in done.values())
    runs = sorted((tmp_path / "runs" / "grid-tiny").glob("*/wandb/offline-run-*"))
    assert len(runs) == 4
    for t in study.get_trials(states=(TrialState.COMPLETE,)):
        attrs = t.user_attrs
        assert Path(attrs["best_checkpoint"]).is_file() and attrs["wandb_run_id"]
        assert attrs["config"]["wandb"]["group"] == "grid-tiny" and attrs["config"]["wandb"]["job_type"] == "ablation"
        assert attrs["config"]["model"]["weights"]["rp"] == (1.0 if cell_of(t).startswith("RP") else 0.0)
        assert t.value == pytest.approx(attrs["best_val_score"])
        record = next(Path(attrs["wandb_run_path"]).glob("run-*.wandb")).read_bytes()
        # the offline run records its group, job type and name (trial number in the name)
        assert b"grid-tiny" in record and b"ablation" in record and f"t{t.number:03d}".encode() in record
    # the rerun finds nothing to do and repeats nothing
    assert sweep_main(["run", str(path)]) == 0
    assert len(open_study(spec).trials) == 4


@pytest.mark.slow
def test_a_trial_that_raises_is_failed_and_the_sweep_goes_on(tmp_path: Path, tiny_data: dict) -> None:
    # a config that parses and builds, and fails once the run reads its data
    grid = [GRID_2X2[0], {"name": "broken", "set": {"data.splits_dir": "nosuch"}}, GRID_2X2[1]]
    path = write_sweep(tmp_path, tiny_data, grid=grid)
    assert sweep_main(["run", str(path)]) == 0
    study = open_study(load_spec(path))
    states = {cell_of(t): t for t in study.trials}
    assert states["broken"].state == TrialState.FAIL
    error = states["broken"].user_attrs["error"]
    assert "nosuch" in error and "split file not found" in error
    assert states["noRP-noEPI"].state == states["RP-noEPI"].state == TrialState.COMPLETE
    # not retried on a plain rerun; --retry-failed queues it again (it fails again, with its message)
    assert sweep_main(["run", str(path)]) == 0 and len(open_study(load_spec(path)).trials) == 3
    assert sweep_main(["run", str(path), "--retry-failed"]) == 0
    assert [cell_of(t) for t in open_study(load_spec(path)).trials].count("broken") == 2


def _wait_for(predicate, timeout: float = 240.0, what: str = "") -> None:  # noqa: ANN001
    start = time.monotonic()
    while not predicate():
        if time.monotonic() - start > timeout:
            raise AssertionError(f"timed out waiting for {what}")
        time.sleep(0.5)


@pytest.mark.slow
def test_killed_worker_resumes_without_repeating_finished_cells(tmp_path: Path, tiny_data: dict) -> None:
    path = write_sweep(tmp_path, tiny_data, grid=GRID_2X2[:3], epochs=5)
    spec = load_spec(path)
    proc = sweep_process("run", str(path))
    study = open_study(spec)
    runs = tmp_path / "runs" / "grid-tiny"

    def second_cell_has_a_checkpoint() -> bool:
        running = study.get_trials(states=(TrialState.RUNNING,))
        return bool(complete_by_cell(study)) and any(
            (runs / cell_of(t) / "checkpoints" / "last.ckpt").exists() for t in running)

    _wait_for(second_cell_has_a_checkpoint, what="one finished cell and a checkpoint of the next")
    proc.send_signal(signal.SIGKILL)
    proc.wait()
    first = complete_by_cell(study)
    killed = study.get_trials(states=(TrialState.RUNNING,))
    assert len(first) == 1 and len(killed) == 1
    assert sweep_main(["run", str(path)]) == 0  # waits for the killed trial to go stale, then retries it
    done = complete_by_cell(open_study(spec))
    assert sorted(done) == sorted(c["name"] for c in GRID_2X2[:3])
    assert all(len(v) == 1 for v in done.values())
    (name, numbers), = first.items()
    assert done[name] == numbers  # the finished cell was not run again
    trials = {t.number: t for t in open_study(spec).trials}
    assert trials[killed[0].number].state == TrialState.FAIL  # marked failed once its heartbeat went stale
    retry = next(t for t in trials.values() if t.system_attrs.get("failed_trial") == killed[0].number)
    assert retry.state == TrialState.COMPLETE and "resumed_from" in retry.user_attrs  # from its last.ckpt


@pytest.mark.slow
def test_two_workers_share_one_sqlite_study_without_duplicates(tmp_path: Path, tiny_data: dict) -> None:
    path = write_sweep(tmp_path, tiny_data, epochs=2)
    assert sweep_main(["run", str(path), "--workers", "2"]) == 0
    study = open_study(load_spec(path))
    done = complete_by_cell(study)
    assert sorted(done) == sorted(c["name"] for c in GRID_2X2)
    assert all(len(v) == 1 for v in done.values())
    workers = {t.user_attrs["worker"] for t in study.get_trials(states=(TrialState.COMPLETE,))}
    assert len(workers) == 2


@pytest.mark.slow
def test_search_respects_its_budget_and_prunes(tmp_path: Path, tiny_data: dict) -> None:
    search = {"model.lr": {"type": "float", "low": 1e-4, "high": 1e-2, "log": True},
              "model.weights.pk": {"type": "float", "low": 0.1, "high": 1.0}}
    path = write_sweep(tmp_path, tiny_data, name="search", epochs=2, search=search, budget={"trials": 3},
                       pruner={"type": "median", "n_startup_trials": 1, "n_warmup_steps": 0})
    assert sweep_main(["run", str(path), "--max-trials", "2"]) == 0
    assert len(open_study(load_spec(path)).trials) == 2  # --max-trials stops this invocation
    assert sweep_main(["run", str(path)]) == 0
    study = open_study(load_spec(path))
    assert len(study.trials) == 3
    assert all(t.state in (TrialState.COMPLETE, TrialState.PRUNED) for t in study.trials)
    assert all(t.intermediate_values for t in study.trials)  # val/score reported every epoch
    assert {"model.lr", "model.weights.pk"} <= set(study.trials[0].params)
    lrs = {t.user_attrs["config"]["model"]["lr"] for t in study.trials if "config" in t.user_attrs}
    assert lrs == {t.params["model.lr"] for t in study.trials if "config" in t.user_attrs}


def test_a_time_budget_caps_every_trial_and_no_override_lifts_it(tmp_path: Path, tiny_data: dict) -> None:
    path = write_sweep(tmp_path, tiny_data, name="timed", search={"model.lr": {"type": "float", "low": 1e-4,
                                                                               "high": 1e-3}},
                       budget={"trials": 2, "trial_minutes": 12.5}, sampler={"n_startup_trials": 2})
    spec = load_spec(path)
    assert spec.trial_minutes == 12.5 and spec.sampler_startup_trials == 2
    config = trial_config(spec, None, {"trainer.max_time": "00:05:00:00"}, {"trainer.max_time": None})
    assert config["trainer"]["max_time"] == "00:00:12:30"  # Lightning's DD:HH:MM:SS
    assert trial_config(load_spec(write_sweep(tmp_path, tiny_data)), None, {})["trainer"].get("max_time") is None


def test_a_search_queues_its_start_once_and_checks_it(tmp_path: Path, tiny_data: dict) -> None:
    search = {"model.lr": {"type": "float", "low": 1e-4, "high": 1e-2},
              "model.network.init_args.channels": {"type": "categorical", "choices": [[4, 8, 16], [6, 12, 24]]}}
    start = {"model.lr": 1e-3, "model.network.init_args.channels": [6, 12, 24]}
    spec = load_spec(write_sweep(tmp_path, tiny_data, name="s", search=search, start_from=[start]))
    study = open_study(spec)
    assert enqueue_start(study, spec) == 1 and enqueue_start(study, spec) == 0  # a rerun queues nothing again
    (queued,) = study.trials
    assert queued.state == TrialState.WAITING
    assert queued.system_attrs["fixed_params"] == {"model.lr": 1e-3, "model.network.init_args.channels": "[6, 12, 24]"}
    # a scalar beside list choices is stored as JSON too, as the worker suggests it
    mixed = {"model.network.init_args.channels": {"type": "categorical", "choices": [None, [6, 12, 24]]}}
    spec = load_spec(write_sweep(tmp_path, tiny_data, name="m", search=mixed,
                                 start_from=[{"model.network.init_args.channels": None}]))
    assert encode_params(spec, spec.start_from[0]) == {"model.network.init_args.channels": "null"}
    for bad, message in (({"model.lr": 1e-3}, r"missing \['model.network.init_args.channels'\]"),
                         ({**start, "model.lr": 1.0}, r"start_from\[0\].model.lr: 1.0 is not in \[0.0001, 0.01\]"),
                         ({**start, "model.network.init_args.channels": [1, 2, 3]}, "is not one of")):
        with pytest.raises(SweepSpecError, match=message):
            load_spec(write_sweep(tmp_path, tiny_data, name="s", search=search, start_from=[bad]))


@pytest.mark.slow
def test_a_timed_search_stops_training_at_its_budget_and_decodes_list_choices(tmp_path: Path,
                                                                               tiny_data: dict) -> None:
    search = {"model.network.init_args.channels": {"type": "categorical", "choices": [[4, 8, 16], [6, 12, 24]]}}
    path = write_sweep(tmp_path, tiny_data, name="timed", epochs=500, search=search,
                       budget={"trials": 1, "trial_minutes": 0.1})
    spec_raw = yaml.safe_load(path.read_text())
    spec_raw["fixed"]["test"] = False
    path.write_text(yaml.safe_dump(spec_raw))
    assert sweep_main(["run", str(path)]) == 0
    (trial,) = open_study(load_spec(path)).trials
    assert trial.state == TrialState.COMPLETE
    channels = trial.user_attrs["config"]["model"]["network"]["init_args"]["channels"]
    assert channels in ([4, 8, 16], [6, 12, 24]) and isinstance(trial.params[next(iter(search))], str)
    assert 1 <= trial.user_attrs["epochs"] < 500  # stopped by the 6 s budget, not by max_epochs
    assert trial.user_attrs["fit_seconds"] < 60 and trial.user_attrs["test"] == {}


def test_search_report_has_importances_and_score_against_time(tmp_path: Path, tiny_data: dict) -> None:
    search = {"model.lr": {"type": "float", "low": 1e-4, "high": 1e-2, "log": True},
              "model.top_k": {"type": "categorical", "choices": [100, 300]}}
    spec = load_spec(write_sweep(tmp_path, tiny_data, name="s", search=search, budget={"trials": 8,
                                                                                       "trial_minutes": 5}))
    study = open_study(spec)
    rng = np.random.default_rng(0)
    distributions = {"model.lr": optuna.distributions.FloatDistribution(1e-4, 1e-2, log=True),
                     "model.top_k": CategoricalDistribution([100, 300])}
    for i in range(8):  # the score rises with the learning rate; top_k does nothing
        lr, top_k = float(10 ** rng.uniform(-4, -2)), int(rng.choice([100, 300]))
        study.add_trial(optuna.trial.create_trial(
            params={"model.lr": lr, "model.top_k": top_k}, distributions=distributions, value=0.5 + 20 * lr,
            user_attrs={"fit_seconds": 60.0 * (i + 1) / 2, "epochs": 4}))
    paths = write_report(spec, study, tmp_path / "report", log_wandb=False)
    importances = paths["importances"].read_text()
    ranked = re.findall(r"^\| (\S+) \| ([\d.]+) \|$", importances, flags=re.M)
    assert [name for name, _ in ranked] == ["model.lr", "model.top_k"] and float(ranked[0][1]) > 0.5
    table = paths["markdown"].read_text()
    assert "| val/score | epochs | fit min |" in table
    best = max(study.trials, key=lambda t: t.value)
    assert table.splitlines()[2].startswith(f"| trial {best.number} |")  # best first
    assert f"| {best.value:.4f} | 4 | {best.user_attrs['fit_seconds'] / 60:.1f} |" in table
    assert paths["plot"].stat().st_size > 10_000


# -- report -------------------------------------------------------------------------------------------------
def _fake_study(spec, metrics: dict[str, tuple[float, float, float]]) -> optuna.Study:  # noqa: ANN001
    study = open_study(spec)
    names = [c.name for c in spec.cells]
    for name, (rep, ms, maa) in metrics.items():
        cell = spec.cell(name)
        config = trial_config(spec, "demo", {**cell.overrides, **(cell.then or {})})
        study.add_trial(optuna.trial.create_trial(
            params={"cell": name}, distributions={"cell": CategoricalDistribution(names)}, value=rep / 100,
            user_attrs={"config": config, "test": {"test/planar/rep_auc": rep / 100, "test/planar/ms_auc": ms / 100,
                                                   "test/pose/maa@10": maa}}))
    return study


def test_report_has_the_layout_of_table_1(tmp_path: Path) -> None:
    text = (REPO / "ablations" / "loss_terms.yaml").read_text().replace(
        "sqlite:///runs/sweeps/loss_terms.db", f"sqlite:///{tmp_path / 'r.db'}")
    (tmp_path / "loss_terms.yaml").write_text(text)
    spec = load_spec(tmp_path / "loss_terms.yaml")
    # the paper's numbers for three rows (the paper); the remaining rows have not run
    study = _fake_study(spec, {"rel+desc": (64.42, 61.87, 0.2834), "pk+rp+rel+desc": (72.47, 69.25, 0.5150),
                               "HyKey": (75.83, 72.05, 0.6718)})
    rows = table_rows(spec, study)
    assert [r.name for r in rows] == [c.name for c in spec.cells if c.replicate == 0]  # the file's order, every cell
    md = markdown_table(spec, rows).splitlines()
    assert md[0] == "|  | pk | rp | rel | desc | epi | Rep AUC | MS AUC | mAA@10 |"
    assert md[2] == "| rel+desc |  |  | x | x |  | 64.42 | 61.87 | 28.34 |"
    assert md[7] == "| pk+rp+rel+desc | x | x | x | x |  | <u>72.47</u> | <u>69.25</u> | <u>51.50</u> |"
    assert md[11] == "| HyKey | x | x | x | x | x | **75.83** | **72.05** | **67.18** |"
    assert md[3].endswith("| - | - | - |")  # a cell without a finished trial
    tex = latex_table(spec, rows)
    assert r"\textbf{75.83}" in tex and r"\underline{72.47}" in tex and tex.count(r"\\") == 11
    assert "HyKey-noPE & \\checkmark & \\checkmark & \\checkmark & \\checkmark &  & - & - & -" in tex
    paths = write_report(spec, study, tmp_path / "report", log_wandb=False)
    assert paths["plot"].stat().st_size > 10_000 and paths["markdown"].read_text().startswith("|  | pk")


def test_schedule_report_plots_warmup_against_maa(tmp_path: Path) -> None:
    text = (REPO / "ablations" / "epi_warmup.yaml").read_text().replace(
        "sqlite:///runs/sweeps/epi_warmup.db", f"sqlite:///{tmp_path / 's.db'}")
    (tmp_path / "epi_warmup.yaml").write_text(text)
    spec = load_spec(tmp_path / "epi_warmup.yaml")
    study = _fake_study(spec, {"warmup-0": (70, 60, 0.5), "warmup-5": (72, 62, 0.6), "never": (74, 63, 0.4),
                               "two-stage": (73, 62, 0.65)})
    rows = table_rows(spec, study)
    assert [r.columns["L_epi from"] for r in rows] == ["epoch 0", "epoch 1", "epoch 2", "epoch 5", "epoch 10",
                                                       "never", "two-stage"]
    assert [r.x for r in rows][:5] == [0.0, 1.0, 2.0, 5.0, 10.0]
    paths = write_report(spec, study, tmp_path / "report", log_wandb=True)
    assert paths["plot"].stat().st_size > 10_000
    assert list((tmp_path / "report" / "wandb").glob("offline-run-*"))  # the W&B summary run


@pytest.mark.slow
def test_a_trial_may_itself_use_ddp(tmp_path: Path, tiny_data: dict) -> None:
    """Two CPU processes (gloo) per trial, two trials in a row: each trial's process group ends with it."""
    path = write_sweep(tmp_path, tiny_data, grid=GRID_2X2[:2])
    sets = ["trainer.devices=2", "trainer.strategy=ddp", "trainer.accelerator=cpu"]
    assert sweep_main(["run", str(path), *(a for s in sets for a in ("--set", s))]) == 0
    study = open_study(load_spec(path))
    done = complete_by_cell(study)
    assert sorted(done) == sorted(c["name"] for c in GRID_2X2[:2])
    runs = tmp_path / "runs" / "grid-tiny"
    for cell in done:
        assert (runs / cell / "trial_config.json").is_file()  # ran in its own DDP process group
        assert len(list((runs / cell / "wandb").glob("offline-run-*"))) == 1  # rank 0 logs, once


def test_report_metrics_by_catalogue_label_name_both_pose_aucs(tmp_path: Path, tiny_data: dict) -> None:
    labels = ["mAA@10", "pose AUC@10 (literature)", "pose AUC@10 (reference, 1 deg)", "H AUC@3px"]
    custom = {"label": "x", "key": "test/planar/mma@5"}
    spec = load_spec(write_sweep(tmp_path, tiny_data, report={"metrics": [*labels, custom]}))
    assert [m.key for m in spec.report_metrics] == ["test/pose/maa@10", "test/pose/auc_exact@10",
                                                    "test/pose/auc_1deg@10", "test/planar/h_auc@3",
                                                    "test/planar/mma@5"]
    with pytest.raises(SweepSpecError, match="unknown metric 'pose AUC'"):
        load_spec(write_sweep(tmp_path, tiny_data, report={"metrics": ["pose AUC"]}))
    with pytest.raises(SweepSpecError, match="report.metrics: no run logs 'test/y'"):  # found before any trial
        load_spec(write_sweep(tmp_path, tiny_data, report={"metrics": [{"label": "x", "key": "test/y"}]}))


@pytest.mark.slow
def test_ctrl_c_marks_the_trial_interrupted_at_once_and_a_rerun_queues_it(tmp_path: Path, tiny_data: dict) -> None:
    """Lightning answers Ctrl-C with sys.exit(1); the trial must still be marked interrupted (FAIL) at once, not
    left RUNNING until its heartbeat goes stale."""
    path = write_sweep(tmp_path, tiny_data, grid=GRID_2X2[:1], epochs=200, grace=600)
    spec = load_spec(path)
    proc = sweep_process("run", str(path))
    study = open_study(spec)
    runs = tmp_path / "runs" / "grid-tiny" / GRID_2X2[0]["name"]
    _wait_for(lambda: (runs / "checkpoints" / "last.ckpt").exists(), what="a running trial with a checkpoint")
    proc.send_signal(signal.SIGINT)
    assert proc.wait(timeout=60) != 0
    (trial,) = study.get_trials()
    assert trial.state == TrialState.FAIL and trial.user_attrs.get("interrupted") is True
    assert enqueue_grid(open_study(spec), spec) == [GRID_2X2[0]["name"]]  # the next run queues it again


def test_bad_cells_are_refused_before_any_trial_starts(tmp_path: Path, tiny_data: dict,
                                                       capsys: pytest.CaptureFixture) -> None:
    grid = [GRID_2X2[0], {"name": "typo", "set": {"model.wieghts": {"rp": 0.0}}},
            {"name": "zero", "set": {"data.frames_per_epoch": 0}}]
    path = write_sweep(tmp_path, tiny_data, grid=grid)
    assert sweep_main(["run", str(path)]) == 2
    err = capsys.readouterr().err
    assert "typo: Group 'model' does not accept option 'wieghts.rp'" in err
    assert "zero: data.frames_per_epoch: must be > 0, got 0" in err and GRID_2X2[0]["name"] + ":" not in err
    assert not (tmp_path / "study.db").exists()  # nothing queued, nothing run
    assert sweep_main(["run", str(write_sweep(tmp_path, tiny_data)), "--set", "trainer.max_epochs=abc"]) == 2
    assert "trainer.max_epochs" in capsys.readouterr().err


@pytest.mark.parametrize("extra, message", [
    ({"budget": 5}, "budget: a mapping is expected"),
    ({"heartbeat": {"interval": "abc"}}, "heartbeat.interval: expected int, got abc"),
    ({"max_retry": -1}, "max_retry >= 0"),
    ({"report": {"metrics": [{"label": "x"}]}}, "report.metrics: 'key' is required"),
    ({"budget": {"trials": 3, "trial_minutes": 0}}, "budget.trial_minutes must be > 0"),
    ({"budget": {"trials": 3, "minutes": 5}}, r"budget: unknown keys \['minutes'\]"),
    ({"sampler": {"n_startup_trials": 0}}, "sampler.n_startup_trials must be >= 1"),
    ({"sampler": {"seed": 3}}, r"sampler: unknown keys \['seed'\]"),
    ({"start_from": [{"model.lr": 1e-3}]}, r"start_from: only a search"),
])
def test_sweep_file_errors_name_the_key(tmp_path: Path, tiny_data: dict, extra: dict, message: str) -> None:
    with pytest.raises(SweepSpecError, match=message):
        load_spec(write_sweep(tmp_path, tiny_data, **extra))


def test_storage_and_set_errors_are_one_line(tmp_path: Path, tiny_data: dict,
                                             capsys: pytest.CaptureFixture) -> None:
    path = write_sweep(tmp_path, tiny_data)
    assert sweep_main(["status", str(path)]) == 0  # a study that never ran: said so, no database created
    assert "no study yet" in capsys.readouterr().out and not (tmp_path / "study.db").exists()
    assert sweep_main(["run", str(path), "--set", "a=[1"]) == 2
    assert "--set 'a=[1': the value is not valid YAML" in capsys.readouterr().err
    assert sweep_main(["run", str(path), "--storage", "sqlite:////proc/no/such.db"]) == 2
    assert "error: the study storage cannot be opened" in capsys.readouterr().err


def test_replicates_and_a_cell_filter_expand_the_grid(tmp_path: Path, tiny_data: dict) -> None:
    spec = load_spec(write_sweep(tmp_path, tiny_data, replicates=3))
    assert [c.name for c in spec.cells][:4] == ["noRP-noEPI", "noRP-noEPI.r1", "noRP-noEPI.r2", "RP-noEPI"]
    assert len(spec.cells) == 12 and {c.group for c in spec.cells} == {c["name"] for c in GRID_2X2}
    two = spec.expanded(2, ["RP-EPI"])
    assert [(c.name, c.replicate) for c in two.cells] == [("RP-EPI", 0), ("RP-EPI.r1", 1)]
    with pytest.raises(SweepSpecError, match="no such grid cells"):
        spec.expanded(1, ["nope"])
    with pytest.raises(SweepSpecError, match="replicates: must be >= 1"):
        load_spec(write_sweep(tmp_path, tiny_data, replicates=0))


@pytest.mark.slow
def test_replicates_train_other_seeds_on_the_same_test_pairs(tmp_path: Path, tiny_data: dict) -> None:
    import csv

    path = write_sweep(tmp_path, tiny_data)
    assert sweep_main(["run", str(path), "--replicates", "2", "--cells", "noRP-noEPI"]) == 0
    study = open_study(load_spec(path))
    done = {cell_of(t): t for t in study.get_trials(states=(TrialState.COMPLETE,))}
    assert set(done) == {"noRP-noEPI", "noRP-noEPI.r1"}
    seeds = {n: t.user_attrs["config"]["seed_everything"] for n, t in done.items()}
    assert seeds["noRP-noEPI.r1"] == seeds["noRP-noEPI"] + 1000
    pairs = {}
    for name, trial in done.items():
        with open(Path(trial.user_attrs["run_dir"]) / "test_pairs.csv") as f:
            pairs[name] = [(r["kind"], r["scene"], r["frame0"]) for r in csv.DictReader(f)]
    assert pairs["noRP-noEPI"] == pairs["noRP-noEPI.r1"] and pairs["noRP-noEPI"]  # paired on the same test pairs


def test_a_study_takes_more_replicates_and_cells_later(tmp_path: Path, tiny_data: dict) -> None:
    """One replicate of one cell first, then the whole grid with two: the new cells run (the cell list of a
    study grows; it is read from the queue, not suggested from a fixed list of choices)."""
    path = write_sweep(tmp_path, tiny_data, grid=GRID_2X2[:2])
    first = GRID_2X2[0]["name"]
    assert sweep_main(["run", str(path), "--cells", first]) == 0
    assert sweep_main(["run", str(path), "--replicates", "2"]) == 0
    study = open_study(load_spec(path))
    states = {cell_of(t): t.state.name for t in study.trials}
    names = [c["name"] for c in GRID_2X2[:2]]
    assert states == {n: "COMPLETE" for n in names + [f"{n}.r1" for n in names]}


@pytest.mark.slow
def test_report_with_replicates_shows_intervals_and_paired_differences(tmp_path: Path, tiny_data: dict) -> None:
    """Two identical cells (same recipe, same replicate seeds) are a tie; the table has mean ± half-width and a
    paired-difference column against compare_to."""
    grid = [{"name": "A", "set": {"model.weights": {"rp": 1.0}}}, {"name": "B", "set": {"model.weights": {"rp": 1.0}}}]
    path = write_sweep(tmp_path, tiny_data, grid=grid, report={"compare_to": "A"})
    assert sweep_main(["run", str(path), "--replicates", "2"]) == 0
    spec = load_spec(path).expanded(2)
    rows = table_rows(spec, open_study(spec))
    assert [r.name for r in rows] == ["A", "B"] and all(len(r.trials) == 2 for r in rows)
    md = markdown_table(spec, rows)
    lines = md.splitlines()
    assert lines[0] == ("|  | pk | rp | rel | desc | epi | Rep AUC | MS AUC | mAA@10 | ΔRep AUC vs A | ΔMS AUC vs A "
                        "| ΔmAA@10 vs A |")
    b_row = lines[3]
    assert b_row.startswith("| B |") and "±" in b_row and b_row.count(" tie") == 3  # identical cells: ties
    assert "**" not in md and "<u>" not in md  # no lead is resolved between identical cells
    assert "Smallest difference these runs resolve" in md
    tex = latex_table(spec, rows)
    assert r"$\pm$" in tex and r"$\Delta$" in tex
    # another reference row from the command line
    assert sweep_main(["report", str(path), "--replicates", "2", "--compare-to", "B", "--no-wandb"]) == 0
    assert "ΔRep AUC vs B" in (tmp_path / "runs" / "grid-tiny" / "report" / "table.md").read_text()
    assert sweep_main(["report", str(path), "--compare-to", "Z", "--no-wandb"]) == 2


def _pairs_file(folder: Path, mma: np.ndarray, errors: np.ndarray) -> None:
    import csv

    folder.mkdir(parents=True, exist_ok=True)
    rows = [{"kind": "planar", "source": "robotic", "scene": "S", "frame0": str(i),
             **{f"{k}@{t:g}": f"{v:.6f}" for k in ("rep", "ms", "mma", "mha") for t in (1, 3, 5, 10, 20)
                for v in [mma[i]]}} for i in range(len(mma))]
    rows += [{"kind": "pose", "source": "robotic", "scene": "S", "frame0": str(i), "error_deg": f"{e:.3f}"}
             for i, e in enumerate(errors)]
    columns = list(dict.fromkeys(k for r in rows for k in r))
    with open(folder / "test_pairs.csv", "w", newline="") as f:
        writer = csv.DictWriter(f, fieldnames=columns)
        writer.writeheader()
        writer.writerows(rows)


def per_pair_study(tmp_path: Path, tiny_data: dict, shifts: dict[str, float], replicates: int, pairs: int,
                   seed_sd: float = 0.0):  # noqa: ANN201 - (spec, study)
    """A grid study of cells A, B, ... compared to A, each replicate a finished trial with a per-pair file: MMA of
    a shared pair effect plus the cell's shift, a seed effect (``seed_sd``) and per-pair noise (sd 0.05)."""
    grid = [{"name": n, "set": {"model.lr": 1e-3 * (i + 1)}} for i, n in enumerate(shifts)]
    path = write_sweep(tmp_path, tiny_data, grid=grid, replicates=replicates,
                       report={"compare_to": next(iter(shifts)), "metrics": ["MMA AUC"]})
    spec = load_spec(path)
    study = open_study(spec)
    rng = np.random.default_rng(0)
    pair = rng.uniform(0.3, 0.7, pairs)
    names = [c.name for c in spec.cells]
    for cell in spec.cells:
        mma = np.clip(pair + shifts[cell.group] + rng.normal(0, 0.05, pairs) + rng.normal(0, seed_sd), 0, 1)
        folder = tmp_path / "runs" / cell.name
        _pairs_file(folder, mma, rng.uniform(0, 30, 40))
        study.add_trial(optuna.trial.create_trial(
            params={"cell": cell.name}, distributions={"cell": CategoricalDistribution(names)}, value=0.5,
            user_attrs={"config": trial_config(spec, "tiny", cell.overrides), "run_dir": str(folder),
                        "test": {"test/planar/mma_auc": mma.mean()}}))
    return spec, study


def test_report_bolds_only_a_lead_whose_paired_interval_excludes_zero(tmp_path: Path, tiny_data: dict) -> None:
    """Per-pair files with known answers: C is truly better than A and B (0.15 on every pair), A and B are the
    same distribution: C is bold, nothing is underlined (A vs B is a tie), and A - B's interval holds zero."""
    spec, study = per_pair_study(tmp_path, tiny_data, {"A": 0.0, "B": 0.0, "C": 0.15}, replicates=2, pairs=80)
    rows = table_rows(spec, study)
    by_name = {r.name: r for r in rows}
    assert [r.name for r in rows] == ["A", "B", "C"]
    assert by_name["C"].differences["MMA AUC"].low > 10 and not by_name["B"].differences["MMA AUC"].excludes_zero()
    md = markdown_table(spec, rows)
    assert "| C |" in md and "**" in md.split("| C |")[1].split("\n")[0] and "<u>" not in md
    paths = write_report(spec, study, tmp_path / "report", log_wandb=False)  # the plot with error bars
    assert paths["plot"].stat().st_size > 10_000


def test_a_worker_runs_any_queued_cell_of_the_file(tmp_path: Path, tiny_data: dict) -> None:
    """Optuna hands a worker whatever trial is queued: a worker started with ``--cells A`` (or before the file
    gained a cell) must still run another command's queued cells with their own overrides and replicate seeds,
    not fail them; a cell the file does not have fails with a message naming the file and its cells."""
    from hykey_lit.sweep.worker import TrialRunner

    grid = [{"name": "A", "set": {"model.lr": 1e-3}}, {"name": "B", "set": {"model.lr": 2e-3}}]
    path = write_sweep(tmp_path, tiny_data, grid=grid, replicates=2)
    spec = load_spec(path)
    study = open_study(spec)
    runner = TrialRunner(spec.expanded(1, ["A"]), study.study_name)  # this worker's own run: one seed of A only
    # another command queued the whole grid with 3 seeds
    assert enqueue_grid(study, spec.expanded(3)) == ["A", "A.r1", "A.r2", "B", "B.r1", "B.r2"]
    resolved = {}
    for _ in range(6):
        trial = study.ask()
        name, stages = runner._stages(trial)
        resolved[name] = (stages[0][1]["model.lr"], runner._seed_offset)
    assert resolved == {"A": (1e-3, 0), "A.r1": (1e-3, 1000), "A.r2": (1e-3, 2000),
                        "B": (2e-3, 0), "B.r1": (2e-3, 1000), "B.r2": (2e-3, 2000)}

    # the file gains a cell while the worker runs; a later command queues it
    grown = [*grid, {"name": "C", "set": {"model.lr": 3e-3}}]
    path = write_sweep(tmp_path, tiny_data, grid=grown, replicates=2)
    assert enqueue_grid(study, load_spec(path).expanded(2, ["C"])) == ["C", "C.r1"]
    for expected_name, expected_offset in (("C", 0), ("C.r1", 1000)):
        name, stages = runner._stages(study.ask())
        assert (name, stages[0][1]["model.lr"], runner._seed_offset) == (expected_name, 3e-3, expected_offset)

    # a cell taken out of the file: the trial fails, and says which cells the file has
    path = write_sweep(tmp_path, tiny_data, grid=grid, replicates=2)
    study.enqueue_trial({"cell": "C.r2"})
    with pytest.raises(KeyError, match=r"grid.yaml: the study queued cell 'C.r2', which the file does not have "
                                       r"\(its cells: A, B\)"):
        runner._stages(study.ask())


def test_a_sweep_files_overrides_are_values_never_instantiated_while_parsing(tmp_path: Path) -> None:
    """jsonargparse calls a ``{class_path: ...}`` it meets under a ``dict[str, Any]``: the schema keeps the
    overrides bare, so reading the file imports and calls nothing (the marker file never appears)."""
    marker = tmp_path / "called"
    call = {"class_path": "os.system", "init_args": {"command": f"touch {marker}"}}
    grid = tmp_path / "grid.yaml"
    grid.write_text(yaml.safe_dump({"name": "g", "base": "tiny", "metric": "val/score", "fixed": {"a": call},
                                    "scales": {"demo": {"b": call}}, "grid": [{"name": "c", "set": {"d": [call]},
                                                                               "then": {"e": call}}]}))
    search = tmp_path / "search.yaml"
    search.write_text(yaml.safe_dump({"name": "s", "base": "tiny", "metric": "val/score",
                                      "search": {"f": {"type": "categorical", "choices": [call, 1]}},
                                      "start_from": [{"f": call}]}))
    spec, searched = load_spec(grid), load_spec(search)
    assert spec.fixed["a"] == call and spec.cell("c").overrides["d"] == [call] and spec.scales["demo"]["b"] == call
    assert searched.params[0].choices == (call, 1) and searched.start_from == ({"f": call},)
    assert not marker.exists()


@pytest.mark.parametrize("text, message", [
    ("budget: {trials: abc}", "budget.trials: expected int, got abc"),
    ("budget: {tirals: 3}", "budget: unknown keys ['tirals']; known: ['trial_minutes', 'trials']"),
    ("direction: up", "direction: expected one of 'maximize', 'minimize', got up"),
    ("report: true", "report: a mapping is expected"),
    ("report: {metrics: [{label: x}]}", "report.metrics: 'key' is required"),
    ("heartbeat: {interval: .inf}", "heartbeat.interval: expected int, got inf"),
    ("pruner: {type: mean}", "pruner.type: expected one of 'median', 'none', got mean"),
])
def test_the_schema_names_the_key_of_a_wrong_type_or_an_unknown_key(tmp_path: Path, text: str,
                                                                     message: str) -> None:
    path = tmp_path / "bad.yaml"
    path.write_text(f"name: x\nbase: tiny\nmetric: val/score\ngrid: [{{name: a}}]\n{text}\n")
    with pytest.raises(SweepSpecError) as info:
        load_spec(path)
    assert str(info.value) == f"{path}: {message}" or str(info.value).startswith(f"{path}: {message}")
    assert "\n" not in str(info.value)
