"""Model, batches, checkpoints, resume and the embedding cache (toy data; no world needed)."""

from __future__ import annotations

import json

import numpy as np
import pytest
import torch
from nn_toys import toy_pairs

from wag.geo import TileGrid
from wag.nn.batches import (
    collate,
    hard_negatives,
    mined_batches,
    non_overlapping_batches,
    rotate_views,
)
from wag.nn.checkpoint import (
    CheckpointError,
    load_checkpoint,
    model_from_checkpoint,
    payload_sha256,
    read_checkpoint,
    save_checkpoint,
)
from wag.nn.embed import EmbeddingCacheError, embed_panoramas, embed_tiles
from wag.nn.model import ModelConfig, SiameseNet, to_input, vgg16_backbone, vgg16_features
from wag.nn.shipped import SHIPPED, resolve_checkpoint_path
from wag.nn.train import train, train_config

TINY = ModelConfig(channels=(8, 8, 16, 16), heads=2, dim=16, aerial_px=32, pano_hw=(16, 64))


def test_model_shapes_and_unit_norm():
    torch.manual_seed(0)
    m = SiameseNet(TINY).eval()
    g = m.embed_ground(torch.rand(3, 3, 16, 64))
    a = m.embed_aerial(torch.rand(5, 3, 32, 32))
    assert g.shape == (3, 16) and a.shape == (5, 16)
    assert torch.allclose(g.norm(dim=1), torch.ones(3), atol=1e-5)
    with pytest.raises(ValueError, match="aerial batch"):
        m.embed_aerial(torch.rand(2, 3, 16, 16))


def test_ground_branch_is_circular_in_azimuth():
    """Rolling the panorama by the backbone stride shifts the feature map exactly (circular
    padding)."""
    torch.manual_seed(0)
    m = SiameseNet(TINY).eval()
    x = torch.rand(1, 3, 16, 64)
    with torch.no_grad():
        f = m.ground.backbone((x - m.ground.mean) / m.ground.std)
        f_rolled = m.ground.backbone((torch.roll(x, 8, dims=3) - m.ground.mean) / m.ground.std)
    assert torch.allclose(torch.roll(f, 1, dims=3), f_rolled, atol=1e-5)


def test_vgg16_layout_matches_torchvision_names():
    feats = vgg16_features()
    assert len(feats) == 31
    names = [k for k in feats.state_dict()]
    convs = [0, 2, 5, 7, 10, 12, 14, 17, 19, 21, 24, 26, 28]
    assert names == [f"{i}.{p}" for i in convs for p in ("weight", "bias")]
    assert sum(p.numel() for p in feats.parameters()) == 14_714_688  # torchvision vgg16().features
    assert isinstance(feats[30], torch.nn.MaxPool2d) and len(vgg16_backbone()) == 30


def test_vgg16_weights_load_from_local_file(tmp_path):
    from wag.nn.model import load_vgg16_weights

    src = vgg16_features()
    full = {f"features.{k}": v for k, v in src.state_dict().items()}
    full["classifier.0.weight"] = torch.zeros(2, 2)
    torch.save(full, tmp_path / "vgg16.pth")
    dst = vgg16_backbone()
    load_vgg16_weights(dst, tmp_path / "vgg16.pth")
    assert torch.equal(dst[28].weight, src[28].weight)
    with pytest.raises(FileNotFoundError, match="vgg16"):
        load_vgg16_weights(dst, tmp_path / "missing.pth")


def test_non_overlapping_batches():
    rng = np.random.default_rng(0)
    xy = rng.uniform(0, 2000, size=(400, 2))
    batches = non_overlapping_batches(xy, 8, 120.0, np.random.default_rng(1))
    assert len(batches) >= 40
    seen = set()
    for b in batches:
        assert len(b) == 8
        for i in range(8):
            for j in range(i + 1, 8):
                assert np.max(np.abs(xy[b[i]] - xy[b[j]])) >= 120.0
        assert not seen & set(b.tolist())
        seen |= set(b.tolist())
    again = non_overlapping_batches(xy, 8, 120.0, np.random.default_rng(1))
    assert all(np.array_equal(a, b) for a, b in zip(batches, again))


def test_hard_negatives_match_brute_force():
    rng = np.random.default_rng(3)
    n, sep = 120, 150.0
    xy = rng.uniform(0, 1500, size=(n, 2))
    sim = rng.normal(size=(n, n)).astype(np.float32)
    nb = hard_negatives(sim, xy, sep, 5, chunk=17)
    for i in range(n):
        ok = [j for j in range(n) if max(abs(xy[i] - xy[j])) >= sep]
        want = sorted(ok, key=lambda j: -sim[i, j])[:5]
        want += [-1] * (5 - len(want))
        assert nb[i].tolist() == want
    with pytest.raises(ValueError, match="sim must be"):
        hard_negatives(sim[:5], xy, sep, 3)


def test_mined_batches_group_hard_negatives_without_overlap():
    rng = np.random.default_rng(4)
    n, bs, sep = 400, 8, 120.0
    xy = rng.uniform(0, 3000, size=(n, 2))
    # samples come in look-alike families of 8 (far apart on the ground): a family is hard for
    # itself
    fam = rng.permutation(n) // 8
    sim = (fam[:, None] == fam[None, :]).astype(np.float32) + rng.uniform(
        0, 0.1, size=(n, n)
    ).astype(np.float32)
    nb = hard_negatives(sim, xy, sep, 7)
    batches = mined_batches(xy, nb, bs, sep, np.random.default_rng(5), hard_frac=1.0)
    assert len(batches) >= 30
    seen = set()
    same_family = []
    for b in batches:
        assert len(b) == bs and not seen & set(b.tolist())
        seen |= set(b.tolist())
        d = np.max(np.abs(xy[b][:, None] - xy[b][None]), axis=2)
        assert np.all(d[~np.eye(bs, dtype=bool)] >= sep)
        same_family.append(np.mean(fam[b[1:]] == fam[b[0]]))
    random = non_overlapping_batches(xy, bs, sep, np.random.default_rng(5))
    random_family = [np.mean(fam[b[1:]] == fam[b[0]]) for b in random]
    assert np.mean(same_family) > 0.5 > 4 * np.mean(random_family)
    again = mined_batches(xy, nb, bs, sep, np.random.default_rng(5), hard_frac=1.0)
    assert all(np.array_equal(a, b) for a, b in zip(batches, again))
    with pytest.raises(ValueError, match="hard_frac"):
        mined_batches(xy, nb, bs, sep, np.random.default_rng(5), hard_frac=1.5)


def test_rotate_views_consistency():
    """A landmark due east (azimuth 90) ends up due south after a quarter turn clockwise, and in
    the west after an east-west mirror, in the panorama and in the aerial image alike."""
    w = 64
    ground = np.zeros((4, w, 3), np.uint8)
    ground[:, w // 4] = 255  # east
    aerial = np.zeros((9, 9, 3), np.uint8)
    aerial[4, 8] = 255  # east of the centre
    g, (a,) = rotate_views(ground, [aerial], 1, False)
    assert np.argmax(g[0, :, 0]) == w // 2 and a[8, 4, 0] == 255  # south
    g, (a,) = rotate_views(ground, [aerial], 0, True)
    assert np.argmax(g[0, :, 0]) == 3 * w // 4 and a[4, 0, 0] == 255  # west
    g, (a,) = rotate_views(ground, [aerial], 4, False)
    assert np.array_equal(g, ground) and np.array_equal(a, aerial)


def test_collate_layout():
    ds = toy_pairs(4)
    b = collate([ds[k] for k in range(4)], True)
    assert b.ground.shape == (4, 3, 16, 64) and b.aerial.shape == (8, 3, 32, 32)
    assert torch.allclose(b.aerial[5], to_input(ds.aerial_semi[1:2])[0])
    assert float(b.ground.max()) <= 1.0


def _tiny_conf(**optim):
    conf = train_config(
        "tiny",
        {
            "data": {"aerial_px": 32, "pano_hw": [16, 64]},
            "model": {"channels": [8, 8, 16, 16], "heads": 2, "dim": 16},
            "optim": {"batch_size": 16, **optim},
            "device": "cpu",
        },
    )
    return conf


def test_resume_gives_identical_continuation(tmp_path):
    train_ds, val_ds = toy_pairs(96, 0), toy_pairs(32, 1)
    conf = _tiny_conf(epochs=3)
    full = train(conf, tmp_path / "a", datasets=(train_ds, val_ds), progress=False)
    part = train(
        conf, tmp_path / "b", datasets=(train_ds, val_ds), progress=False, stop_after_epochs=1
    )
    assert not part.exists()  # interrupted: no final.pt yet
    assert read_checkpoint(tmp_path / "b" / "last.pt")["meta"]["epoch"] == 1
    resumed = train(conf, tmp_path / "b", datasets=(train_ds, val_ds), progress=False)
    a, b = read_checkpoint(full), read_checkpoint(resumed)
    assert a["payload_sha256"] == b["payload_sha256"]
    strip = lambda h: [{k: v for k, v in r.items() if k != "samples_per_s"} for r in h]  # noqa: E731
    assert strip(a["meta"]["history"]) == strip(b["meta"]["history"])
    hist = a["meta"]["history"]
    assert [r["epoch"] for r in hist] == [1, 2, 3]
    assert hist[-1]["train_loss"] < hist[0]["train_loss"]
    # a different configuration refuses to resume the same folder
    with pytest.raises(CheckpointError, match="different configuration"):
        train(
            _tiny_conf(epochs=4, lr=1e-2),
            tmp_path / "b",
            datasets=(train_ds, val_ds),
            progress=False,
        )


def test_mined_training_resumes_identically_and_old_runs_resume(tmp_path):
    train_ds, val_ds = toy_pairs(96, 0), toy_pairs(32, 1)
    conf = _tiny_conf(epochs=2)
    conf["mining"]["hard_frac"] = 0.5
    full = train(conf, tmp_path / "a", datasets=(train_ds, val_ds), progress=False)
    train(conf, tmp_path / "b", datasets=(train_ds, val_ds), progress=False, stop_after_epochs=1)
    resumed = train(conf, tmp_path / "b", datasets=(train_ds, val_ds), progress=False)
    assert read_checkpoint(full)["payload_sha256"] == read_checkpoint(resumed)["payload_sha256"]
    # a run folder written before the mining option existed still resumes under the defaults
    plain = _tiny_conf(epochs=2)
    train(plain, tmp_path / "c", datasets=(train_ds, val_ds), progress=False, stop_after_epochs=1)
    obj = read_checkpoint(tmp_path / "c" / "last.pt")
    del obj["meta"]["train_config"]["mining"]

    save_checkpoint(
        tmp_path / "c" / "last.pt", model_from_checkpoint(obj), obj["meta"], obj["train_state"]
    )
    assert train(plain, tmp_path / "c", datasets=(train_ds, val_ds), progress=False).exists()


def _strings(obj):
    """Every string in a JSON-like object (dict keys too)."""
    if isinstance(obj, dict):
        for k, v in obj.items():
            yield from _strings(k)
            yield from _strings(v)
    elif isinstance(obj, list | tuple):
        for v in obj:
            yield from _strings(v)
    elif isinstance(obj, str):
        yield obj


def test_a_fine_tuning_records_its_init_by_name_and_sha256_not_by_path(tmp_path):
    from wag.data.manifest import sha256_file
    from wag.nn.checkpoint import checkpoint_name

    train_ds, val_ds = toy_pairs(96, 0), toy_pairs(32, 1)
    torch.manual_seed(2)
    init = save_checkpoint(tmp_path / "deep" / "folder" / "tiny-init.pt", SiameseNet(TINY), {})
    conf = _tiny_conf(epochs=2)
    conf["init"] = str(init.resolve())  # an absolute path, as `make checkpoints` may give
    train(conf, tmp_path / "run", datasets=(train_ds, val_ds), progress=False, stop_after_epochs=1)
    final = train(conf, tmp_path / "run", datasets=(train_ds, val_ds), progress=False)  # resumes
    meta = read_checkpoint(final)["meta"]
    recorded = {k: v for k, v in meta.items() if k not in ("path", "sha256")}  # read's own
    assert meta["init_meta"]["init"] == meta["train_config"]["init"] == "tiny-init.pt"
    assert meta["init_meta"]["init_sha256"] == sha256_file(init)
    assert not [s for s in _strings(recorded) if s.startswith("/") or str(tmp_path) in s]
    # another init file under the same name is another configuration
    torch.manual_seed(3)
    save_checkpoint(init, SiameseNet(TINY), {})
    train(conf, tmp_path / "b", datasets=(train_ds, val_ds), progress=False, stop_after_epochs=1)
    torch.manual_seed(4)
    save_checkpoint(init, SiameseNet(TINY), {})
    with pytest.raises(CheckpointError, match="different configuration"):
        train(conf, tmp_path / "b", datasets=(train_ds, val_ds), progress=False)
    # the bytes of a shipped checkpoint, wherever they lie, are that checkpoint
    copy = tmp_path / "copy.pt"
    copy.write_bytes(resolve_checkpoint_path("trinomial").read_bytes())
    assert checkpoint_name(copy) == checkpoint_name("trinomial") == "trinomial"


def test_no_shipped_checkpoint_names_a_machine_path():
    """Shipped checkpoints name their init by name and sha256 (checkpoint_name), and record no
    path of the machine that trained them: no string of their metadata starts with '/', nor
    holds a home, temp or work folder."""
    for name in SHIPPED:
        obj = torch.load(resolve_checkpoint_path(name), map_location="cpu", weights_only=True)
        bad = [
            s
            for s in _strings(obj["meta"])
            if s.startswith(("/", "~", "\\")) or any(d in s for d in ("/work", "/home", "/tmp"))
        ]
        assert not bad, (name, bad)
        init = obj["meta"].get("init_meta", {}).get("init")
        if init is not None:
            assert init in SHIPPED, (name, init)  # every shipped fine-tuning starts from one
            assert obj["meta"]["train_config"]["init"] == init
            want = obj["meta"]["init_meta"]["init_sha256"]
            assert read_checkpoint(init)["meta"]["sha256"] == want, (name, init)


def test_checkpoint_roundtrip_and_refusals(tmp_path):
    torch.manual_seed(1)
    m = SiameseNet(TINY)
    path = save_checkpoint(tmp_path / "m.pt", m, {"preset": "x"})
    m2, meta = load_checkpoint(path, device="cpu")
    assert payload_sha256(m2.state_dict()) == payload_sha256(m.state_dict())
    assert meta["preset"] == "x" and len(meta["sha256"]) == 64 and m2.config == TINY
    x = torch.rand(2, 3, 32, 32)
    m.eval()
    assert torch.equal(m.embed_aerial(x), m2.embed_aerial(x))

    data = bytearray(path.read_bytes())
    trunc = tmp_path / "trunc.pt"
    trunc.write_bytes(bytes(data[: len(data) // 2]))
    with pytest.raises(CheckpointError, match="cannot be read"):
        load_checkpoint(trunc)
    # flip bytes inside the largest tensor's storage: torch still reads it, the checksum does not
    # match
    big = max(m.state_dict().items(), key=lambda kv: kv[1].numel())[1]
    needle = big.detach().contiguous().view(torch.uint8).numpy().tobytes()[:64]
    at = bytes(data).find(needle)
    assert at > 0
    data[at : at + 8] = bytes(255 - v for v in data[at : at + 8])
    flipped = tmp_path / "flipped.pt"
    flipped.write_bytes(bytes(data))
    with pytest.raises(CheckpointError, match="checksum"):
        load_checkpoint(flipped)
    other = tmp_path / "other.pt"
    torch.save({"weights": torch.zeros(2)}, other)
    with pytest.raises(CheckpointError, match="not a wag-siamese checkpoint"):
        load_checkpoint(other)
    with pytest.raises(CheckpointError, match="does not exist"):
        load_checkpoint(tmp_path / "nope.pt")


class FakeWorld:
    """The part of the world interface embedding needs: a grid, a version, tile images."""

    def __init__(self, version="fake-1", rows=5, cols=7):
        self.grid = TileGrid((0.0, 0.0), 60.0, rows, cols)
        self.version = version

    def render_tile(self, i, j, size_px=32):
        rng = np.random.default_rng([i, j])
        return rng.integers(0, 256, size=(size_px, size_px, 3), dtype=np.uint8)

    def iter_tiles(self, size_px=32, indices=None, batch=256):
        idx = np.arange(self.grid.n_tiles) if indices is None else np.asarray(indices)
        for s in range(0, len(idx), batch):
            sub = idx[s : s + batch]
            yield (
                sub,
                np.stack([self.render_tile(*divmod(int(t), self.grid.cols), size_px) for t in sub]),
            )


def test_embed_tiles_cache(tmp_path, monkeypatch):
    import wag.nn.embed as emb_mod

    monkeypatch.setattr(emb_mod, "CHUNK_TILES", 8)  # several parts
    torch.manual_seed(0)
    m = SiameseNet(TINY).eval()
    world = FakeWorld()
    ref, _ = embed_tiles(world, m, 32, cache_dir=False, progress=False, batch=4)
    direct = emb_mod.embed_aerial_images(
        m, np.stack([world.render_tile(*divmod(t, 7), 32) for t in range(35)])
    )
    np.testing.assert_allclose(ref, direct, atol=1e-6)
    assert ref.dtype == np.float32 and np.allclose(np.linalg.norm(ref, axis=1), 1, atol=1e-5)

    cache = tmp_path / "cache"
    # an interrupted run: the first part exists, the rest is computed on resume
    calls = []
    orig = emb_mod._embed_range

    def counting(world_, model_, idx, *a, **k):
        calls.append(len(idx))
        return orig(world_, model_, idx, *a, **k)

    monkeypatch.setattr(emb_mod, "_embed_range", counting)
    emb_mod.save_npy(cache / "part00000.npy", ref[:8])
    (cache / "meta.json").write_text(json.dumps({**_meta_of(world, m), "complete": False}))
    e, meta = embed_tiles(world, m, 32, cache_dir=cache, progress=False, batch=4)
    assert calls == [8, 8, 8, 3]
    np.testing.assert_allclose(e, ref, atol=1e-6)
    assert meta["world_version"] == "fake-1" and meta["dtype"] == "float32"
    calls.clear()
    e2, _ = embed_tiles(world, m, 32, cache_dir=cache, progress=False)
    assert calls == [] and np.array_equal(e, e2)
    # mismatches are refused
    with pytest.raises(EmbeddingCacheError, match="world_version"):
        embed_tiles(FakeWorld("fake-2"), m, 32, cache_dir=cache, progress=False)
    m_other = SiameseNet(TINY)
    with pytest.raises(EmbeddingCacheError, match="weights_sha256"):
        embed_tiles(world, m_other, 32, cache_dir=cache, progress=False)
    # a corrupted array is refused
    arr = np.load(cache / "embeddings.npy")
    arr[0, 0] += 1.0
    np.save(cache / "embeddings.npy", arr)
    with pytest.raises(EmbeddingCacheError, match="sha256"):
        embed_tiles(world, m, 32, cache_dir=cache, progress=False)


def _meta_of(world, model):
    import hashlib

    from wag.nn.embed import CACHE_FORMAT, model_identity

    idx = np.arange(world.grid.n_tiles, dtype=np.int64)
    from wag.nn.data import world_identity

    return {
        "format": CACHE_FORMAT,
        "grid": world.grid.to_dict(),
        **world_identity(world),
        **model_identity(model),
        "model_config": model.config.to_dict(),
        "size_px": 32,
        "dtype": "float32",
        "dim": 16,
        "n_tiles": 35,
        "indices_sha256": hashlib.sha256(idx.tobytes()).hexdigest(),
    }


def test_embed_panoramas_matches_model():
    torch.manual_seed(0)
    m = SiameseNet(TINY).eval()
    panos = np.random.default_rng(0).integers(0, 256, size=(70, 16, 64, 3), dtype=np.uint8)
    q = embed_panoramas(m, panos, batch=32)
    with torch.no_grad():
        ref = m.embed_ground(to_input(panos)).numpy()
    np.testing.assert_allclose(q, ref, atol=1e-5)
