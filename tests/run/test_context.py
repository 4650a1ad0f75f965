"""Fitting on another source (`--train`), the task a run is for, and the folders it refuses."""

from __future__ import annotations

import pytest

from mpbench.core.errors import MpbenchError
from mpbench.core.task import AV1, AV2
from mpbench.data.bulk import LoadOptions
from mpbench.run.context import TrainSource, check_train_task
from mpbench.run.suites import run_accuracy
from tests.data.av1_files import av1_csv, write_files
from tests.registry_util import temp_model
from tests.run.test_runner import SixModes


@pytest.fixture
def opts(tmp_path):
    return LoadOptions(cache_dir=tmp_path / "cache", progress=False)


def folder(path, ids):
    write_files(path, {f"data/{i}.csv": av1_csv(seed=i) for i in ids})
    return f"av1:{path}"


def test_fit_on_one_folder_score_another(tmp_path, opts):
    train = folder(tmp_path / "a", range(0, 12))
    data = folder(tmp_path / "b", range(50, 55))
    with temp_model("test_six", SixModes, modes=6):
        run = run_accuracy(
            ["test_six"],
            data=data,
            split="all",
            train=train,
            out=tmp_path / "r",
            load_options=opts,
        )
    assert sorted(SixModes.fitted_on, key=int) == [str(i) for i in range(12)]
    h = run.header
    assert h.train_data == train and h.train_split == "all" and h.data == data
    assert h.train_content_hash and h.train_content_hash != h.content_hash
    assert {r.n for r in run.select() if r.k == 1} == {5}
    assert any("fitted on 12 scenes of split all of " + train in n for n in h.notes)
    fit = [r for r in run.records if r.metric == "fit_s"]
    assert fit[0].split == "all" and fit[0].n == 12


def test_fitting_on_the_scored_source_needs_a_held_out_split(tmp_path, opts):
    data = folder(tmp_path / "b", range(50, 55))
    with temp_model("test_six", SixModes, modes=6):
        run = run_accuracy(
            ["test_six"], data=data, split="all", out=tmp_path / "r", load_options=opts
        )
    assert "which --split all includes" in run.errors[0].message


def test_train_of_an_official_layout_is_its_train_folder(tmp_path):
    write_files(tmp_path, {f"{f}/data/1.csv": av1_csv() for f in ("train", "val")})
    assert TrainSource.of(f"av1:{tmp_path}", "synthetic") == TrainSource(f"av1:{tmp_path}")
    assert TrainSource.of(f"av1:{tmp_path}/val", "x").split == "all"
    assert TrainSource.of("synthetic:seed=3", "synthetic").split == "train"


def test_train_of_another_datasets_task_needs_task(tmp_path):
    with pytest.raises(MpbenchError, match=r"--train av2:x: data of the av2 task.*give --task"):
        check_train_task("av2:x", "av1:y", task_given=False)
    check_train_task("av2:x", "av1:y", task_given=True)
    check_train_task("synthetic", "av1:y", task_given=False)  # both av1


def test_train_data_too_short_for_the_task_is_one_line(tmp_path, opts):
    train = folder(tmp_path / "a", range(0, 4))  # Argoverse 1: 50 steps, the av2 task needs 110
    with temp_model("test_six", SixModes, modes=6):
        run = run_accuracy(
            ["test_six"],
            data="synthetic:scenes=20",
            train=train,
            task=AV1,
            out=tmp_path / "r",
            load_options=opts,
        )
        assert not run.errors
        with pytest.raises(MpbenchError, match="no scene with 50 observed"):
            run_accuracy(
                ["test_six"],
                data=train,
                split="all",
                task=AV2,
                out=tmp_path / "r2",
                load_options=opts,
            )


def test_a_run_folder_refuses_another_task(tmp_path, opts):
    run_accuracy(["constant_velocity"], data="synthetic:scenes=20", out=tmp_path, load_options=opts)
    with pytest.raises(MpbenchError, match=r"holds another run \(task"):
        run_accuracy(
            ["constant_velocity"],
            data="synthetic:scenes=20",
            task="obs=10,horizon=20",
            out=tmp_path,
            load_options=opts,
        )


# ------------------------------------------------- identity by content (fit against scored)

LEAK_IDS = range(40)  #: enough scenes for a hash split with train and test scenes


def _fitted(tmp_path, opts, train: str, data: str):
    """Fit SixModes on `train`, score split test of `data`: (the run, the scene ids fitted on)."""
    with temp_model("test_six", SixModes, modes=6):
        run = run_accuracy(
            ["test_six"], data=data, train=train, out=tmp_path / "r", load_options=opts
        )
    return run, set(SixModes.fitted_on)


@pytest.mark.parametrize("spelling", ["trailing slash", "dot slash", "symlink", "archive"])
def test_the_scored_source_spelled_another_way_fits_on_its_train_split(
    tmp_path, opts, monkeypatch, spelling
):
    from mpbench.data.splits import split_of
    from tests.data.av1_files import write_tar

    files = {f"data/{i}.csv": av1_csv(seed=i) for i in LEAK_IDS}
    write_files(tmp_path / "d", files)
    monkeypatch.chdir(tmp_path)
    data = "av1:d/data"
    if spelling == "symlink":
        (tmp_path / "link").symlink_to(tmp_path / "d" / "data")
    if spelling == "archive":
        write_tar(tmp_path / "d.tar.xz", list(files.items()))
    train = {
        "trailing slash": "av1:d/data/",
        "dot slash": "av1:./d/data",
        "symlink": "av1:link",
        "archive": "av1:d.tar.xz",
    }[spelling]
    run, fitted = _fitted(tmp_path, opts, train, data)
    assert not run.errors
    assert fitted == {str(i) for i in LEAK_IDS if split_of(str(i)) == "train"}
    assert run.header.train_split == "train"
    if spelling == "archive":  # found by content: the header says so
        assert any("holds the same scenes as --data" in n for n in run.header.notes)


@pytest.mark.parametrize("layout", ["parent folder", "renamed copy"])
def test_fitting_on_scored_scenes_is_refused_naming_both_and_the_count(tmp_path, opts, layout):
    from mpbench.data.splits import split_of

    test_ids = [i for i in LEAK_IDS if split_of(str(i)) == "test"]
    data = folder(tmp_path / "big" / "d", LEAK_IDS)
    if layout == "parent folder":  # the scored folder and more scenes beside it
        write_files(tmp_path / "big" / "e", {f"{i}.csv": av1_csv(seed=i) for i in range(90, 95)})
        train = f"av1:{tmp_path / 'big'}"
    else:  # the scored test scenes under other ids (file names), and others
        renamed = {f"x{i}.csv": av1_csv(seed=i) for i in test_ids}
        write_files(tmp_path / "c", {**renamed, "99.csv": av1_csv(seed=99)})
        train = f"av1:{tmp_path / 'c'}"
    with (
        temp_model("test_six", SixModes, modes=6),
        pytest.raises(MpbenchError) as e,
    ):
        run_accuracy(["test_six"], data=data, train=train, out=tmp_path / "r", load_options=opts)
    msg = str(e.value)
    assert "\n" not in msg and train in msg and data in msg
    assert f"share {len(test_ids)} of" in msg
    if layout == "renamed copy":
        assert "0 under the same ids" in msg


def test_the_identity_sees_an_edited_file_without_a_cache(tmp_path):
    from mpbench.run.context import open_run

    off = LoadOptions(cache=False, progress=False)
    data = folder(tmp_path / "d", LEAK_IDS)
    open_run(data, split="all", out=tmp_path / "r", load_options=off)
    victim = tmp_path / "d" / "data" / "3.csv"
    victim.write_bytes(av1_csv(seed=77))  # another recording under the same name
    with pytest.raises(MpbenchError, match=r"holds another run \(content_hash"):
        open_run(data, split="all", out=tmp_path / "r", load_options=off)


def test_the_run_refuses_other_train_scenes_than_an_earlier_session_fitted_on(tmp_path, opts):
    data = folder(tmp_path / "b", range(50, 55))
    with temp_model("test_six", SixModes, modes=6):
        run_accuracy(
            ["test_six"],
            data=data,
            split="all",
            train=folder(tmp_path / "a", range(12)),
            out=tmp_path / "r",
            load_options=opts,
        )
        with pytest.raises(MpbenchError, match="an earlier session fitted on other scenes"):
            run_accuracy(
                ["constant_velocity"],
                data=data,
                split="all",
                train=folder(tmp_path / "a2", range(20, 30)),
                out=tmp_path / "r",
                load_options=opts,
            )
