"""``wag eval-styles`` of pose-aware networks (wag.studies.vigor_protocols): the numbers against a
brute-force computation (every tile rendered on its own, the similarity (Q, tiles, K) by loops,
the ranks by counting), the lock entry made from them, a panorama network's output as before,
and the cameras a pose network cannot take."""

from __future__ import annotations

import json

import numpy as np
import pytest
import torch

from wag.cli import main
from wag.geo import POSITIVE, SEMI_POSITIVE
from wag.nn.model import ModelConfig, SiameseNet, to_input
from wag.nn.pose import PoseModelConfig, PoseNet

SMALL = dict(channels=(8, 8, 16, 16), heads=2, dim=16)
TRAINED_ON = [{"preset": "singapore", "seed": 1000}]


@pytest.fixture(scope="module")
def pose_ckpt(tmp_path_factory):
    """A random-weights pose network saved under a shipped pose network's name (its table label
    is then that name, as in the lock), trained for fov90 on a Singapore world."""
    from wag.nn.checkpoint import save_checkpoint

    torch.manual_seed(3)
    net = PoseNet(PoseModelConfig(**SMALL)).eval()
    with torch.no_grad():
        for safa in (net.ground_safa, net.aerial_safa):  # spatial weights far from uniform
            for p in (safa.w1, safa.w2):
                p.normal_(0.0, 0.3)
    root = tmp_path_factory.mktemp("styles-pose")
    meta = {"camera": "fov90", "train_worlds": TRAINED_ON}
    return save_checkpoint(root / "rewag-fov90.pt", net, meta), net


def _brute_force(world, net: PoseNet, queries) -> dict[str, dict[str, float]]:
    """The figures of every query kind, from tiles rendered one by one and explicit loops."""
    n, k = world.grid.n_tiles, net.config.headings
    tiles = np.stack([world.render_tile(*world.grid.ij_of_index(t)) for t in range(n)])
    with torch.no_grad():
        aerial = net.embed_aerial_headings(to_input(tiles)).numpy().astype(np.float64)
        ground = net.embed_ground(to_input(queries.images)).numpy().astype(np.float64)
    rows = []
    for q in range(len(ground)):
        sim = np.array([[aerial[t, b] @ ground[q] for b in range(k)] for t in range(n)])
        t0 = int(world.grid.index_of_xy(queries.xy[q : q + 1])[0])
        theta = float(queries.heading_deg[q])
        b0 = int(round(theta * k / 360.0)) % k
        score = sim.max(axis=1)  # each tile by its best bin
        bt, bb = np.unravel_index(int(np.argmax(sim)), sim.shape)
        err = abs((360.0 * bb / k - theta + 180.0) % 360.0 - 180.0)
        rows.append(
            (
                int(np.sum(sim >= sim[t0, b0]) - 1),  # rank of (true tile, true bin)
                int(np.sum(score >= score[t0]) - 1),  # rank of the true tile
                err,
                int(np.argmax(sim[t0]) == b0),
            )
        )
    r = np.array(rows, np.float64)
    out = {}
    for kind, code in (("positive", POSITIVE), ("semi_positive", SEMI_POSITIVE)):
        m = r[queries.kind == code]
        out[kind] = {
            "r1_pose": np.mean(m[:, 0] == 0),
            "r1_tile": np.mean(m[:, 1] == 0),
            "r5_tile": np.mean(m[:, 1] < 5),
            "median_rank_pose": np.median(m[:, 0]),
            "median_rank_tile": np.median(m[:, 1]),
            "heading_err_med_deg": np.median(m[:, 2]),
            "own_bin_acc": np.mean(m[:, 3]),
        }
    return out


def test_pose_eval_styles_matches_a_brute_force_count(
    pose_ckpt, singapore, wag_data, tmp_path, capsys
):
    from wag.nn.evaluate_pose import sample_pose_queries
    from wag.nn.manifest_entries import POSE_STYLE_KEYS, lock_record
    from wag.world.camera import Camera

    path, net = pose_ckpt
    out, md = tmp_path / "styles.json", tmp_path / "styles.md"
    argv = ["eval-styles", str(path), "--worlds", "singapore", "--queries", "4"]
    argv += ["--camera", "fov72", "--json", str(out), "--markdown", str(md), "--no-progress"]
    assert main(argv) == 0
    printed = capsys.readouterr().out
    res = json.loads(out.read_text())
    assert res["camera"] == "fov72" and res["networks"]["rewag-fov90"]["headings"] == 16
    sg = res["worlds"]["singapore"]
    assert sg["database"] == "city" and sg["n_database"] == 256  # the whole 16 x 16 grid
    cell = sg["cells"]["rewag-fov90"]
    assert cell["protocol"] == "same-area"  # the checkpoint says it trained on singapore
    split = singapore.tile_indices_of_split("test")
    queries = sample_pose_queries(
        singapore, "test", 4, 0, Camera.from_name("fov72"), split, progress=False
    )
    want = _brute_force(singapore, net, queries)
    for kind, figures in want.items():
        for key, value in figures.items():
            assert cell[kind][key] == pytest.approx(value, abs=1e-9), (kind, key)
    assert 0 < want["positive"]["median_rank_tile"] < 255  # not a degenerate ranking
    rows = md.read_text().splitlines()
    assert rows[0].startswith("| network (trained on) | world | protocol | queries | R@1 pose")
    pos = want["positive"]
    assert rows[2].startswith("| rewag-fov90 (singapore) | singapore | same-area | positive | ")
    assert rows[2].endswith(
        f" | {pos['median_rank_tile']:g} | {pos['heading_err_med_deg']:.1f}"
        f" | {100 * pos['own_bin_acc']:.1f} |"
    )
    # chance over 256 tiles x 16 bins: 1 / 4096, 1 / 256, 5 / 256, rank 127.5, 90 deg, 1 / 16
    assert rows[-1] == "| chance | singapore | | | 0.0244 | 0.39 | 1.95 | 127.5 | 90 | 6.2 |"
    assert "camera fov72" in printed and rows[2] in printed
    # the lock records these numbers for the shipped pose network of that name
    extra = lock_record("rewag-fov90", res)["extra"]
    assert extra["retrieval_camera"] == "fov72" and "--camera fov72" in extra["retrieval_command"]
    got = extra["retrieval_styles"]["singapore"]
    assert got["protocol"] == "same-area" and set(got["positive"]) == set(POSE_STYLE_KEYS)
    for key in POSE_STYLE_KEYS:
        assert got["semi_positive"][key] == round(want["semi_positive"][key], 4)


def test_a_panorama_networks_table_keeps_its_form(singapore, wag_data, tmp_path, capsys):
    """No camera, no heading keys: the cells hold what they held, the direct evaluation's."""
    from wag.nn.checkpoint import load_checkpoint, save_checkpoint
    from wag.nn.evaluate import evaluate_retrieval, miss_breakdown

    torch.manual_seed(4)
    path = save_checkpoint(
        tmp_path / "pano.pt", SiameseNet(ModelConfig(**SMALL)), {"train_worlds": TRAINED_ON}
    )
    net, _ = load_checkpoint(path, device="cpu")
    out = tmp_path / "s.json"
    argv = ["eval-styles", str(path), "--worlds", "singapore", "--queries", "3", "--json", str(out)]
    assert main([*argv, "--no-progress"]) == 0
    printed = capsys.readouterr().out.splitlines()
    res = json.loads(out.read_text())
    assert set(res) == {"networks", "worlds", "n_queries", "query_seed", "world_seed"}
    assert res["networks"]["pano"] == {"checkpoint": str(path), "train_styles": ["singapore"]}
    cell = res["worlds"]["singapore"]["cells"]["pano"]
    direct, stats = evaluate_retrieval(singapore, net, "test", 3, 0, "city", progress=False)
    extra = miss_breakdown(stats, singapore.grid)
    assert cell == {
        "protocol": "same-area",
        **{k: json.loads(json.dumps({**r.to_dict(), **extra[k]})) for k, r in direct.items()},
    }
    assert printed[0].startswith("R@1 / R@10 (%) / median rank (0 = first)")
    assert printed[1] == "| network (trained on) | queries | singapore |"


@pytest.mark.parametrize(
    ("camera", "meta_camera", "expected"),
    [
        ("pano", "fov90", "--camera pano: a pose-aware network takes a limited-FOV pinhole camera"),
        ("fov60-100", "fov90", "--camera fov60-100, a range of fields of view"),
        ("fisheye", "fov90", "--camera fisheye: not a camera name"),
        (None, "fov60-100", "r trained for fov60-100, a range of fields of view"),
    ],
)
def test_a_camera_a_pose_network_cannot_take_is_one_line(
    camera, meta_camera, expected, tmp_path, capsys
):
    from wag.nn.checkpoint import save_checkpoint

    meta = {"camera": meta_camera}
    path = save_checkpoint(tmp_path / "r.pt", PoseNet(PoseModelConfig(**SMALL)), meta)
    argv = ["eval-styles", str(path), "--worlds", "singapore", "--no-progress"]
    assert main(argv + (["--camera", camera] if camera else [])) == 2
    err = capsys.readouterr().err
    assert err.count("\n") == 1 and expected in err and "Traceback" not in err, err
