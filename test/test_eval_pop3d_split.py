"""3D-POP training splits (TrainingSplit/{Train,Val,Test}) and calibration pickles."""

from __future__ import annotations

import json
import pickle

import numpy as np
import pytest
from pop3d_split_fixture import (
    BIRDS,
    FILTER_SHIFT_PX,
    HEIGHT,
    SEQUENCE,
    SPLIT_FRAMES,
    TRIAL,
    WIDTH,
    simulate,
    write_dataset,
)

from muppet3d_ros.cli import main
from muppet3d_ros.core.calibration import CalibrationError, load_calibration
from muppet3d_ros.eval.pop3d import (
    Pop3DError,
    is_pop3d,
    load_sequence,
    sequence_dir,
    split_of,
)
from muppet3d_ros.models.factory import default_weights


@pytest.fixture(scope="module")
def dataset(tmp_path_factory):
    root = tmp_path_factory.mktemp("pop3d_split")
    sim = simulate()
    write_dataset(root, sim)
    return root, sim


def test_each_split_reads_its_own_files_and_the_sequences_calibration(dataset):
    root, sim = dataset
    for split, span in SPLIT_FRAMES.items():
        path = sequence_dir(root, SEQUENCE, split)
        assert split_of(path) == split and is_pop3d(path)
        seq = load_sequence(path)
        t = np.array(span)
        assert seq.split == split and seq.trial == TRIAL and seq.subjects == BIRDS
        assert seq.cameras == ["cam1", "cam2", "cam3", "cam4"] and seq.num_individuals == 2
        np.testing.assert_array_equal(seq.frames, np.arange(len(t)))
        np.testing.assert_allclose(seq.keypoints3d, sim.poses3d[t], atol=1e-9)
        # Upstream reads a split's 2D truth from Keypoint2DFiltered.
        truth2d = np.moveaxis(sim.keypoints2d[t], 1, 0)
        np.testing.assert_allclose(seq.keypoints2d, truth2d + FILTER_SHIFT_PX, atol=1e-9)
        np.testing.assert_allclose(
            load_sequence(path, filtered_2d=False).keypoints2d, truth2d, atol=1e-9
        )
        assert (seq.rig["cam1"].width, seq.rig["cam1"].height) == (WIDTH, HEIGHT)
        np.testing.assert_allclose(seq.rig["cam3"].t, sim.rig[2].t, atol=1e-12)
        assert seq.video_path("cam2") == path / f"{TRIAL}-Cam2.mp4"
        assert len(list(seq.iter_video("cam2"))) == len(t)


def test_split_names_and_missing_splits_say_what_is_wrong(dataset):
    root, _ = dataset
    with pytest.raises(Pop3DError, match="split must be one of"):
        sequence_dir(root, SEQUENCE, "test")
    seq_dir = sequence_dir(root, SEQUENCE)
    assert split_of(seq_dir) is None and not is_pop3d(seq_dir)
    with pytest.raises(Pop3DError, match="exactly one trial"):
        load_sequence(seq_dir)


def test_eval_on_the_test_split_folder(dataset, tmp_path, capsys):
    root, _ = dataset
    split = sequence_dir(root, SEQUENCE, "Test")
    assert main(["eval", str(split), "--out", str(tmp_path), "--device", "cpu"]) == 0
    print(capsys.readouterr().out)
    metrics = json.loads((tmp_path / "metrics.json").read_text())
    assert metrics["meta"]["frames"] == len(SPLIT_FRAMES["Test"])
    assert metrics["pose3d"]["overall"]["pck10"] > 0.5


def test_train_evaluate_and_train_on_splits(dataset, tmp_path, capsys):
    root, _ = dataset
    test = sequence_dir(root, SEQUENCE, "Test")
    args = ["train", "--evaluate", str(default_weights("fast")), "--data", str(test)]
    assert main([*args, "--device", "cpu"]) == 0
    scores = json.loads(capsys.readouterr().out.strip().splitlines()[-1])
    print(scores)
    assert scores["images"] > 0 and scores["pck10"] > 0.5
    train = sequence_dir(root, SEQUENCE, "Train")
    out = tmp_path / "run"
    argv = ["train", "--data", str(train), "--out", str(out), "--epochs", "1", "--every", "3"]
    assert main([*argv, "--device", "cpu", "--width", "8"]) == 0
    coco = json.loads((out / f"data_{TRIAL}_Train" / "annotations.json").read_text())
    assert len(coco["images"]) == 4 * len(range(0, len(SPLIT_FRAMES["Train"]), 3))
    assert (out / "best.pt").exists()


@pytest.mark.filterwarnings("ignore:the matrix subclass:PendingDeprecationWarning")
@pytest.mark.parametrize("protocol", range(pickle.HIGHEST_PROTOCOL + 1))
def test_calibration_pickles_of_every_protocol_and_matrices_load(tmp_path, protocol):
    K = np.matrix([[2595.1, 0.0, 1888.8], [0.0, 2584.2, 1070.1], [0.0, 0.0, 1.0]])
    dist = np.matrix([[0.035, -0.064, -0.003, -0.0026, 0.050]])
    rvec, tvec = np.array([[2.08], [0.63], [-0.37]]), np.array([[-112.5], [-392.2], [3475.9]])
    for name, pair in (("Intrinsics", (K, dist)), ("Extrinsics", (rvec, tvec))):
        data = pickle.dumps(pair, protocol=protocol)
        if protocol < 4:  # as numpy 1.x names its reconstructor (protocol 4+ frames names)
            data = data.replace(b"numpy._core.multiarray", b"numpy.core.multiarray")
        (tmp_path / f"T-Cam1-{name}.p").write_bytes(data)
    cam = load_calibration(tmp_path)["cam1"]
    np.testing.assert_array_equal(cam.K, np.asarray(K))
    np.testing.assert_array_equal(cam.dist[:5], np.asarray(dist).ravel())
    np.testing.assert_allclose(cam.t, tvec.ravel() / 1000)


def test_calibration_pickles_refuse_other_codecs(tmp_path):
    # Protocol 2 spells bytes as _codecs.encode(text, 'latin1'); any other codec is refused.
    data = pickle.dumps((np.eye(3), np.zeros(5)), protocol=2).replace(b"latin1", b"rot13_")
    (tmp_path / "T-Cam1-Intrinsics.p").write_bytes(data)
    (tmp_path / "T-Cam1-Extrinsics.p").write_bytes(pickle.dumps((np.zeros(3), np.zeros(3))))
    with pytest.raises(CalibrationError, match="refusing to decode bytes with codec"):
        load_calibration(tmp_path)
