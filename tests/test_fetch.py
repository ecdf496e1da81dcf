"""The Static Maps / Street View fetchers against a scripted stand-in API on 127.0.0.1.

The server answers 403 to a bad key, 429 and 500 now and then, truncates bodies and drops
connections, on a deterministic schedule keyed by the request, and counts every good answer.
"""

from __future__ import annotations

import io
import json
import logging
import math
import threading
import urllib.parse
import zlib
from http.server import BaseHTTPRequestHandler, ThreadingHTTPServer
from pathlib import Path

import numpy as np
import pytest
from PIL import Image

from wag.data.fetch import (
    ApiClient,
    FetchError,
    InvalidKeyError,
    RetryPolicy,
    TokenBucket,
    read_key,
    redact,
)
from wag.data.fetch_pano import assemble_panorama, fetch_route, read_route_file, resample_route
from wag.data.fetch_tiles import cached_ok, fetch_tiles, plan_area, tile_path
from wag.geo import LocalFrame

KEY = "AIzaTESTKEY-0123456789_secret"
A = 6378137.0


def tile_image(center: str, px: int) -> bytes:
    rng = np.random.default_rng(zlib.crc32(center.encode()))
    buf = io.BytesIO()
    Image.fromarray(rng.integers(0, 256, (px, px, 3), dtype=np.uint8)).save(buf, format="PNG")
    return buf.getvalue()


def env_colour(az: np.ndarray, el: np.ndarray) -> np.ndarray:
    """A smooth colour for every direction (azimuth clockwise from north, elevation), float RGB."""
    return np.stack(
        [128 + 90 * np.sin(az), 128 + 90 * np.cos(az), 128 + 90 * np.sin(2 * el)], axis=-1
    )


def view_image(heading_deg: float, fov_deg: float, px: int, pitch_deg: float = 0.0) -> bytes:
    """A pinhole view of :func:`env_colour`, rendered pixel by pixel: camera coordinates (x right,
    y up, f forward), tilted up by the pitch, then turned clockwise by the heading."""
    f = (px / 2) / math.tan(math.radians(fov_deg) / 2)
    x = np.arange(px) + 0.5 - px / 2
    y = px / 2 - (np.arange(px) + 0.5)
    xx, yy = np.meshgrid(x, y)
    p, h = math.radians(pitch_deg), math.radians(heading_deg)
    e0, n0, u0 = (
        xx,
        yy * -math.sin(p) + f * math.cos(p),
        yy * math.cos(p) + f * math.sin(p),
    )  # heading north
    e, n = e0 * math.cos(h) + n0 * math.sin(h), -e0 * math.sin(h) + n0 * math.cos(h)
    az, el = np.arctan2(e, n), np.arctan2(u0, np.hypot(e, n))
    buf = io.BytesIO()
    Image.fromarray(np.clip(np.rint(env_colour(az, el)), 0, 255).astype(np.uint8)).save(
        buf, format="PNG"
    )
    return buf.getvalue()


class StandIn:
    """State of the stand-in API: the fault schedule and the counts."""

    def __init__(self, faults: bool = True, always_truncate: set[str] | None = None):
        self.faults, self.always_truncate = faults, always_truncate or set()
        self.attempts: dict[str, int] = {}
        self.ok: dict[str, int] = {}
        self.seen = {"403": 0, "429": 0, "500": 0, "truncate": 0, "drop": 0}
        self.lock = threading.Lock()
        self.no_imagery: set[str] = set()

    def action(self, ident: str) -> str:
        with self.lock:
            n = self.attempts[ident] = self.attempts.get(ident, 0) + 1
        if ident in self.always_truncate:
            return "truncate"
        if not self.faults:
            return "ok"
        mode = zlib.crc32(ident.encode()) % 6
        schedule = {0: [], 1: ["429"], 2: ["500"], 3: ["truncate"], 4: ["drop"], 5: ["500", "429"]}[
            mode
        ]
        return schedule[n - 1] if n <= len(schedule) else "ok"


def make_handler(state: StandIn):
    class Handler(BaseHTTPRequestHandler):
        def log_message(self, *args):  # quiet
            pass

        def _send(
            self,
            code: int,
            body: bytes,
            ctype: str,
            truncate: bool = False,
            headers: dict | None = None,
        ):
            self.send_response(code)
            self.send_header("Content-Type", ctype)
            self.send_header("Content-Length", str(len(body)))
            for k, v in (headers or {}).items():
                self.send_header(k, v)
            self.end_headers()
            self.wfile.write(body[: len(body) // 2] if truncate else body)
            if truncate:
                self.close_connection = True

        def do_GET(self):
            url = urllib.parse.urlparse(self.path)
            q = dict(urllib.parse.parse_qsl(url.query))
            if url.path.endswith("/metadata"):
                if q.get("key") != KEY:
                    return self._send(
                        200,
                        json.dumps(
                            {
                                "status": "REQUEST_DENIED",
                                "error_message": "The provided API key is invalid.",
                            }
                        ).encode(),
                        "application/json",
                    )
                if q["location"] in state.no_imagery:
                    return self._send(200, b'{"status": "ZERO_RESULTS"}', "application/json")
                lat, lon = map(float, q["location"].split(","))
                doc = {
                    "status": "OK",
                    "pano_id": f"P{q['location']}",
                    "date": "2020-06",
                    "location": {"lat": lat + 1e-5, "lng": lon},
                    "copyright": "(c) Google",
                }
                return self._send(200, json.dumps(doc).encode(), "application/json")
            if q.get("key") != KEY:
                with state.lock:
                    state.seen["403"] += 1
                return self._send(403, b"The provided API key is invalid.", "text/plain")
            if not url.path.endswith(("/staticmap", "/streetview")):
                return self._send(404, b"not found", "text/plain")
            if url.path.endswith("/staticmap"):
                ident = q["center"]
                body = tile_image(q["center"], int(q["size"].split("x")[0]) * int(q["scale"]))
            else:
                ident = f"{q['pano']}|{q['heading']}|{q['pitch']}"
                body = view_image(
                    float(q["heading"]),
                    float(q["fov"]),
                    int(q["size"].split("x")[0]),
                    float(q["pitch"]),
                )
            act = state.action(ident)
            with state.lock:
                if act != "ok":
                    state.seen[act] += 1
            if act == "429":
                return self._send(429, b"rate limited", "text/plain", headers={"Retry-After": "0"})
            if act == "500":
                return self._send(500, b"backend error", "text/plain")
            if act == "drop":
                self.close_connection = True
                return
            if act == "truncate":
                return self._send(200, body, "image/png", truncate=True)
            with state.lock:
                state.ok[ident] = state.ok.get(ident, 0) + 1
            return self._send(200, body, "image/png")

    return Handler


@pytest.fixture()
def server():
    servers = []

    def start(state: StandIn) -> str:
        srv = ThreadingHTTPServer(("127.0.0.1", 0), make_handler(state))
        threading.Thread(
            target=srv.serve_forever, kwargs={"poll_interval": 0.02}, daemon=True
        ).start()
        servers.append(srv)
        return f"http://127.0.0.1:{srv.server_address[1]}"

    yield start
    for srv in servers:
        srv.shutdown()
        srv.server_close()


def client(base: str, key: str = KEY, sleeps: list | None = None, **kw) -> ApiClient:
    rec = sleeps if sleeps is not None else []
    return ApiClient(
        key=key,
        base_url=base,
        rate_per_s=1e6,
        retry=kw.pop("retry", RetryPolicy(6, 0.01, 1.0)),
        timeout_s=5.0,
        sleep=rec.append,
        **kw,
    )


def no_key_anywhere(root: Path) -> None:
    for p in root.rglob("*"):
        if p.is_file():
            data = p.read_bytes()
            assert KEY.encode() not in data and b"key=" not in data, p


def no_temp_files(root: Path) -> None:
    assert not [p for p in root.rglob("*") if ".tmp-" in p.name]


# ---------------------------------------------------------------------------------------------
# Tile geometry against closed-form Web Mercator
# ---------------------------------------------------------------------------------------------


@pytest.mark.parametrize(
    "area, lat, tile_m, crop", [("chicago", 41.88, 60.0, 540), ("singapore", 1.30, 90.0, 603)]
)
def test_tile_centres_against_closed_form_web_mercator(area, lat, tile_m, crop):
    plan = plan_area(area)
    assert plan.zoom == 20
    mpp = 2 * math.pi * A * math.cos(math.radians(lat)) / (256 * 2**20)  # closed form
    assert plan.m_per_px(lat) == pytest.approx(mpp, rel=1e-12)
    assert 640 * mpp >= tile_m  # one image covers a tile ...
    assert 640 * mpp / 2 < tile_m  # ... and zoom 21 would not
    world_px = 256 * 2**20
    mx = lambda lon: math.radians(lon) / (2 * math.pi) * world_px  # noqa: E731

    def my(la_):
        return math.log(math.tan(math.pi / 4 + math.radians(la_) / 2)) / (2 * math.pi) * world_px

    for i, j in [
        (0, 0),
        (plan.grid.rows // 2, plan.grid.cols // 2),
        (plan.grid.rows - 2, plan.grid.cols - 2),
    ]:
        left, top, right, bottom = plan.crop_box_px(i)
        w, h = right - left, bottom - top
        # a crop is the tile: about tile_m / m_per_px (closed form at this row's latitude) both
        # ways; the local frame measures on the WGS84 ellipsoid, Web Mercator on a sphere: radii
        # differ by <= e^2 = 0.67 %
        lat_i = plan.center_latlon(i, j)[0]
        res = 2 * math.pi * A * math.cos(math.radians(lat_i)) / world_px
        assert w == pytest.approx(tile_m / res, rel=8e-3) and h == pytest.approx(
            tile_m / res, rel=8e-3
        )
        assert (left + right) / 2 == pytest.approx(320, abs=1e-6) and (
            top + bottom
        ) / 2 == pytest.approx(320, abs=1e-3)
        assert left >= 0 and top >= 0 and right <= 640 and bottom <= 640
        # adjacent tile centres, in Web Mercator pixels (closed form), are exactly one crop apart:
        # no seam
        (la, lo), (la_e, lo_e), (la_s, lo_s) = (
            plan.center_latlon(i, j),
            plan.center_latlon(i, j + 1),
            plan.center_latlon(i + 1, j),
        )
        assert mx(lo_e) - mx(lo) == pytest.approx(w, rel=1e-9)
        assert my(la) - my(la_s) == pytest.approx(
            (h + (plan.crop_box_px(i + 1)[3] - plan.crop_box_px(i + 1)[1])) / 2, rel=1e-6
        )
        assert (
            abs(my(la) - my(la_e)) < 1e-6 and abs(mx(lo) - mx(lo_s)) < 1e-6
        )  # rows east-west, columns north-south
    assert round(tile_m / mpp) == crop
    assert plan.params(0, 0)["size"] == "640x640" and plan.params(0, 0)["maptype"] == "satellite"


def test_bbox_plan_covers_the_box():
    plan = plan_area("box", bbox=(41.80, -87.70, 41.81, -87.68), tile_m=60.0)
    box_w = (
        math.radians(0.02)
        * 6378137
        * math.cos(math.radians(41.80))
        / math.sqrt(1 - 0.00669438 * math.sin(math.radians(41.8)) ** 2)
    )
    assert plan.grid.cols == math.ceil(box_w / 60.0)
    assert plan.grid.rows * 60.0 >= 0.01 * 111_000 * 0.99
    with pytest.raises(FetchError, match="needs --tile-m"):
        plan_area("box", bbox=(41.80, -87.70, 41.81, -87.68))
    with pytest.raises(FetchError, match="unknown area 'paris'"):
        plan_area("paris")
    with pytest.raises(FetchError, match="window"):
        plan_area("singapore", window=(0, 17, 0, 2))


# ---------------------------------------------------------------------------------------------
# Throttle, back-off, redaction
# ---------------------------------------------------------------------------------------------


class FakeClock:
    def __init__(self):
        self.t = 0.0

    def __call__(self) -> float:
        return self.t

    def sleep(self, s: float) -> None:
        self.t += s


def test_token_bucket_rate_closed_form():
    clock = FakeClock()
    bucket = TokenBucket(rate_per_s=5.0, burst=3, clock=clock, sleep=clock.sleep)
    for _ in range(13):
        bucket.acquire()
    assert clock.t == pytest.approx((13 - 3) / 5.0)  # a burst of 3, then one every 0.2 s
    clock.t += 10.0  # idle: refills to the burst only
    t0 = clock.t
    for _ in range(4):
        bucket.acquire()
    assert clock.t - t0 == pytest.approx(0.2)


def test_backoff_is_exponential_jittered_seeded_and_capped():
    pol = RetryPolicy(max_attempts=10, base_s=1.0, max_s=8.0)
    a = [pol.delay(k, np.random.default_rng(7)) for k in range(6)]
    b = [pol.delay(k, np.random.default_rng(7)) for k in range(6)]
    assert a == b
    for k, d in enumerate(a):
        assert 0.5 * min(8.0, 2.0**k) <= d < min(8.0, 2.0**k)


def test_redact():
    url = f"https://maps.googleapis.com/maps/api/staticmap?center=1,2&key={KEY}&zoom=20"
    assert KEY not in redact(url) and "key=REDACTED&zoom=20" in redact(url)
    assert redact(f"error with {KEY} inside", KEY) == "error with REDACTED inside"
    assert KEY not in repr(ApiClient(key=KEY))


def test_read_key(monkeypatch):
    monkeypatch.delenv("WAG_TEST_KEY", raising=False)
    with pytest.raises(FetchError, match="WAG_TEST_KEY is not set"):
        read_key("WAG_TEST_KEY")
    monkeypatch.setenv("WAG_TEST_KEY", KEY)
    assert read_key("WAG_TEST_KEY") == KEY


# ---------------------------------------------------------------------------------------------
# Tiles against the stand-in server
# ---------------------------------------------------------------------------------------------


def small_plan(window=(10, 14, 20, 25)):
    return plan_area("chicago", window=window, image_px=16)


def test_every_tile_cached_exactly_once_despite_faults(server, tmp_path, caplog):
    caplog.set_level(logging.DEBUG, logger="wag")
    state = StandIn()
    plan = small_plan()
    sleeps: list[float] = []
    cl = client(server(state), sleeps=sleeps)
    rep = fetch_tiles(plan, tmp_path / "chicago", cl, progress=False)
    assert (rep.fetched, rep.skipped, rep.total) == (20, 0, 20)
    centres = {plan.params(i, j)["center"] for i, j in plan.tiles()}
    assert set(state.ok) == centres and all(v == 1 for v in state.ok.values())
    assert all(
        state.seen[k] > 0 for k in ("429", "500", "truncate", "drop")
    )  # every fault was exercised
    assert cl.stats["retries"] == sum(state.attempts.values()) - 20 == len(sleeps)
    for i, j in plan.tiles():
        assert tile_path(tmp_path / "chicago", i, j).read_bytes() == tile_image(
            plan.params(i, j)["center"], 16
        )
    meta = json.loads((tmp_path / "chicago" / "tiles.json").read_text())
    assert meta["complete"] and meta["window"] == [10, 14, 20, 25] and meta["zoom"] == plan.zoom
    no_key_anywhere(tmp_path)
    no_temp_files(tmp_path)
    assert not [r for r in caplog.records if KEY in r.getMessage() or "key=" in r.getMessage()]
    assert caplog.records  # retries were logged (redacted)


def test_interrupted_fetch_resumes_without_refetching(server, tmp_path):
    state = StandIn()
    plan = small_plan()
    done = []

    def interrupt(i, j):
        done.append((i, j))
        if len(done) == 7:
            raise KeyboardInterrupt

    with pytest.raises(KeyboardInterrupt):
        fetch_tiles(plan, tmp_path / "c", client(server(state)), progress=False, on_tile=interrupt)
    assert not json.loads((tmp_path / "c" / "tiles.json").read_text())["complete"]
    rep = fetch_tiles(plan, tmp_path / "c", client(server(state)), progress=False)
    assert (rep.fetched, rep.skipped) == (13, 7)
    assert len(state.ok) == 20 and all(v == 1 for v in state.ok.values())
    rep = fetch_tiles(plan, tmp_path / "c", client(server(state)), progress=False)
    assert (rep.fetched, rep.skipped) == (0, 20)
    # a larger window reuses the cached tiles; another zoom or size is refused
    rep = fetch_tiles(
        small_plan((10, 14, 20, 26)), tmp_path / "c", client(server(state)), progress=False
    )
    assert (rep.fetched, rep.skipped) == (4, 20)
    with pytest.raises(FetchError, match=r"other \['zoom', 'image_px'\]"):
        fetch_tiles(
            plan_area("chicago", window=(10, 14, 20, 25), image_px=32),
            tmp_path / "c",
            client(server(state)),
            progress=False,
        )


def test_partial_response_never_leaves_a_corrupt_file(server, tmp_path):
    plan = small_plan((0, 1, 0, 3))
    bad = plan.params(0, 1)["center"]
    state = StandIn(faults=False, always_truncate={bad})
    sleeps: list[float] = []
    with pytest.raises(
        FetchError,
        match=r"tile \(0, 1\): gave up after 4 attempts \(last: (IncompleteRead|invalid)",
    ):
        fetch_tiles(
            plan,
            tmp_path / "c",
            client(server(state), sleeps=sleeps, retry=RetryPolicy(4, 0.5, 1.0)),
            progress=False,
        )
    assert not tile_path(tmp_path / "c", 0, 1).exists()
    assert cached_ok(tile_path(tmp_path / "c", 0, 0), (16, 16))
    no_temp_files(tmp_path)
    assert (
        len(sleeps) == 3
        and 0.25 <= sleeps[0] < 0.5
        and 0.5 <= sleeps[1] < 1.0
        and 0.5 <= sleeps[2] < 1.0
    )
    # a corrupt file left by something else is detected and refetched on resume
    tile_path(tmp_path / "c", 0, 0).write_bytes(tile_image(plan.params(0, 0)["center"], 16)[:30])
    state.always_truncate.clear()
    rep = fetch_tiles(plan, tmp_path / "c", client(server(state)), progress=False)
    assert (rep.fetched, rep.skipped) == (3, 0)  # the corrupt (0, 0), then (0, 1) and (0, 2)
    assert [state.ok[plan.params(0, j)["center"]] for j in range(3)] == [2, 1, 1]


def test_invalid_key_stops_with_a_clear_message(server, tmp_path):
    state = StandIn(faults=False)
    bad_key = "AIzaWRONG-key_0000"
    with pytest.raises(InvalidKeyError, match=r"rejected the key \(HTTP 403") as exc:
        fetch_tiles(
            small_plan(), tmp_path / "c", client(server(state), key=bad_key), progress=False
        )
    assert bad_key not in str(exc.value) and state.seen["403"] == 1  # stopped at the first answer
    assert not list((tmp_path / "c").glob("tiles/*"))
    for p in (tmp_path / "c").rglob("*"):
        if p.is_file():
            assert bad_key.encode() not in p.read_bytes()


def test_client_error_is_not_retried(server, tmp_path):
    state = StandIn(faults=False)
    cl = client(server(state))
    with pytest.raises(FetchError, match="HTTP 404"):
        cl.get("/no/such/api", {"center": "1,2"}, lambda b: b, "probe")
    assert cl.stats["requests"] == 1


def data_cli(argv: list[str]) -> int:
    """``wag data ...`` through the command's entry point (which imports only wag.cli.data)."""
    from wag.cli import main

    return main(argv)


def test_cli_fetch_tiles(server, tmp_path, monkeypatch, capsys):
    main = data_cli

    state = StandIn()
    base = server(state)
    monkeypatch.setenv("WAG_DATA", str(tmp_path))
    monkeypatch.delenv("MY_MAPS_KEY", raising=False)
    args = [
        "data",
        "fetch-tiles",
        "singapore",
        "--key-env",
        "MY_MAPS_KEY",
        "--window",
        "0:2,3:5",
        "--image-px",
        "16",
        "--base-url",
        base,
        "--rate",
        "1000",
        "--backoff-s",
        "0.001",
        "--no-progress",
    ]
    assert main(args[:3] + ["--dry-run"]) == 0  # the plan, without a key
    out = capsys.readouterr().out
    assert "16 x 16 tiles of 90 m, zoom 20, 256 in the window" in out and "256 requests left" in out
    assert main(args) == 2
    assert "MY_MAPS_KEY is not set" in capsys.readouterr().err
    monkeypatch.setenv("MY_MAPS_KEY", KEY)
    assert main(args) == 0
    out = capsys.readouterr().out
    assert "4 fetched" in out and "retries" in out and KEY not in out
    assert len(list((tmp_path / "real" / "singapore" / "tiles").glob("*.png"))) == 4
    n_requests = sum(state.attempts.values())
    monkeypatch.setenv("MY_MAPS_KEY", "wrong")
    assert main(args) == 0  # all cached: no request at all
    assert (
        sum(state.attempts.values()) == n_requests
        and "0 fetched, 4 already cached" in capsys.readouterr().out
    )
    no_key_anywhere(tmp_path)


# ---------------------------------------------------------------------------------------------
# Panoramas
# ---------------------------------------------------------------------------------------------


def test_assemble_panorama_matches_the_scene():
    px, fov, hw = 48, 90.0, (32, 64)
    heads = [0.0, 90.0, 180.0, 270.0]
    views = [np.asarray(Image.open(io.BytesIO(view_image(h, fov, px)))) for h in heads]
    pano, covered = assemble_panorama(views, heads, fov, hw)
    az = 2 * np.pi * np.arange(hw[1]) / hw[1]
    el = np.pi / 2 - np.pi * (np.arange(hw[0]) + 0.5) / hw[0]
    azz, ell = np.meshgrid(az, el)
    # a direction is seen iff |tan el| <= cos(delta) tan(fov/2), delta = azimuth from the nearest
    # heading
    delta = (azz + np.pi / 4) % (np.pi / 2) - np.pi / 4
    inside = np.abs(np.tan(ell)) < np.cos(delta) * math.tan(math.radians(fov / 2)) - 0.02
    outside = np.abs(np.tan(ell)) > np.cos(delta) * math.tan(math.radians(fov / 2)) + 0.02
    assert covered[inside].all() and not covered[outside].any()
    err = np.abs(pano.astype(float) - env_colour(azz, ell))[covered]
    assert err.max() < 6.0 and err.mean() < 1.5
    assert (pano[~covered] == 0).all()


def test_assemble_pitched_views_covers_the_sphere():
    px, fov, hw = 48, 90.0, (32, 64)
    poses = [(h, p) for p in (0.0, 60.0, -60.0) for h in (0.0, 90.0, 180.0, 270.0)]
    views = [np.asarray(Image.open(io.BytesIO(view_image(h, fov, px, p)))) for h, p in poses]
    pano, covered = assemble_panorama(views, [h for h, _ in poses], fov, hw, [p for _, p in poses])
    az = 2 * np.pi * np.arange(hw[1]) / hw[1]
    el = np.pi / 2 - np.pi * (np.arange(hw[0]) + 0.5) / hw[0]
    azz, ell = np.meshgrid(az, el)
    assert covered[np.abs(ell) < np.radians(80)].all() and covered.mean() > 0.97
    err = np.abs(pano.astype(float) - env_colour(azz, ell))[
        covered & (np.abs(ell) < np.radians(80))
    ]
    assert err.max() < 8.0 and err.mean() < 1.5


def test_route_panoramas_against_stand_in(server, tmp_path):
    state = StandIn()
    base = server(state)
    frame = LocalFrame(1.2935, 103.7805)
    pts = frame.latlon_of_xy(np.array([[0.0, 0.0], [100.0, 0.0], [100.0, 150.0]]))
    state.no_imagery.add(f"{pts[1][0]:.7f},{pts[1][1]:.7f}")
    doc = fetch_route(
        pts,
        tmp_path / "r1",
        client(base),
        frame,
        n_headings=4,
        fov_deg=90,
        view_px=32,
        pano_hw=(16, 32),
        pitches_deg=(0.0, 60.0),
        progress=False,
    )
    assert [p["status"] for p in doc["points"]] == ["OK", "ZERO_RESULTS", "OK"]
    assert len(state.ok) == 16 and all(
        v == 1 for v in state.ok.values()
    )  # 2 panoramas x 4 headings x 2 pitches
    np.testing.assert_allclose(
        doc["points"][2]["xy"], [100.0, 150.0 + 1e-5 * math.pi / 180 * 6335439], atol=0.05
    )
    pano = np.asarray(Image.open(tmp_path / "r1" / "pano" / "0.png"))
    assert pano.shape == (16, 32, 3)
    n_ok = sum(state.ok.values())
    doc2 = fetch_route(
        pts,
        tmp_path / "r1",
        client(base),
        frame,
        n_headings=4,
        fov_deg=90,
        view_px=32,
        pano_hw=(16, 32),
        pitches_deg=(0.0, 60.0),
        progress=False,
    )
    assert (
        doc2["points"] == doc["points"] and sum(state.ok.values()) == n_ok
    )  # resume: nothing refetched
    no_key_anywhere(tmp_path)
    no_temp_files(tmp_path)
    with pytest.raises(InvalidKeyError, match="REQUEST_DENIED"):
        fetch_route(
            pts,
            tmp_path / "r2",
            client(base, key="bad"),
            frame,
            view_px=32,
            pano_hw=(16, 32),
            progress=False,
        )


def test_route_files_and_resampling(tmp_path):
    frame = LocalFrame(41.88, -87.63)
    ll = frame.latlon_of_xy(np.array([[0.0, 0.0], [300.0, 0.0], [300.0, 400.0]]))
    (tmp_path / "r.csv").write_text("lat,lon\n" + "\n".join(f"{a},{b}" for a, b in ll) + "\n")
    gj = {
        "type": "Feature",
        "geometry": {"type": "LineString", "coordinates": [[b, a] for a, b in ll]},
    }
    (tmp_path / "r.geojson").write_text(json.dumps(gj))
    for name in ("r.csv", "r.geojson"):
        np.testing.assert_allclose(read_route_file(tmp_path / name), ll, atol=1e-9)
    pts = frame.xy_of_latlon(resample_route(ll, frame, 250.0))
    np.testing.assert_allclose(pts, [[0, 0], [250, 0], [300, 200]], atol=1e-6)
    (tmp_path / "bad.csv").write_text("41.0,-87.0\nnorth,west\n")
    with pytest.raises(FetchError, match=r"bad\.csv:2"):
        read_route_file(tmp_path / "bad.csv")
    for line, what in (("95,10", "latitude 95"), ("-90.5,10", "latitude -90.5")):
        (tmp_path / "far.csv").write_text(f"lat,lon\n41.0,-87.0\n{line}\n")
        with pytest.raises(FetchError, match=rf"far\.csv:3: {what} is outside \[-90, 90\]"):
            read_route_file(tmp_path / "far.csv")
    (tmp_path / "far.csv").write_text("41.0,180.5\n")
    with pytest.raises(FetchError, match=r"far\.csv:1: longitude 180.5 is outside \[-180, 180\]"):
        read_route_file(tmp_path / "far.csv")
    line = {"type": "LineString", "coordinates": [[-87.0, 41.0], [10.0, 95.0]]}
    (tmp_path / "far.geojson").write_text(json.dumps(line))
    with pytest.raises(FetchError, match=r"coordinate 1 \(\[lon, lat\]\): latitude 95"):
        read_route_file(tmp_path / "far.geojson")
    ok = [[-90.0, -180.0], [90.0, 180.0]]  # the bounds themselves are valid
    (tmp_path / "edge.csv").write_text("\n".join(f"{a},{b}" for a, b in ok) + "\n")
    np.testing.assert_array_equal(read_route_file(tmp_path / "edge.csv"), ok)


def test_cli_fetch_panoramas(server, tmp_path, monkeypatch, capsys):
    state = StandIn()
    base = server(state)
    monkeypatch.setenv("WAG_DATA", str(tmp_path))
    monkeypatch.setenv("MY_MAPS_KEY", KEY)
    frame = LocalFrame(1.2935, 103.7805)  # the singapore preset's frame
    ll = frame.latlon_of_xy(np.array([[100.0, 100.0], [400.0, 100.0]]))
    (tmp_path / "one-north.csv").write_text(
        "lat,lon\n" + "\n".join(f"{a:.9f},{b:.9f}" for a, b in ll) + "\n"
    )
    args = [
        "data",
        "fetch-panoramas",
        "singapore",
        "--route",
        str(tmp_path / "one-north.csv"),
        "--spacing-m",
        "100",
        "--key-env",
        "MY_MAPS_KEY",
        "--view-px",
        "16",
        "--pano-hw",
        "8,16",
        "--base-url",
        base,
        "--rate",
        "1000",
        "--backoff-s",
        "0.001",
        "--no-progress",
    ]
    monkeypatch.delenv("MY_MAPS_KEY")
    assert data_cli([*args, "--dry-run"]) == 0  # the plan, without a key or a request
    out = capsys.readouterr().out
    assert "route one-north: 4 points every 100 m" in out and not state.attempts
    assert "4 views per panorama" in out
    assert "4 metadata requests (free) and at most 16 view requests left" in out
    monkeypatch.setenv("MY_MAPS_KEY", KEY)
    assert data_cli(args) == 0
    assert "route one-north: 4 panoramas of 4 points" in capsys.readouterr().out
    assert data_cli([*args, "--dry-run"]) == 0  # everything cached now
    assert "0 metadata requests (free) and at most 0 view requests left" in capsys.readouterr().out
    doc = json.loads(
        (tmp_path / "real" / "singapore" / "routes" / "one-north" / "route.json").read_text()
    )
    np.testing.assert_allclose(
        [p["requested_latlon"] for p in doc["points"]],
        frame.latlon_of_xy(np.array([[100.0 + 100 * k, 100.0] for k in range(4)])),
        atol=1e-9,
    )
    no_key_anywhere(tmp_path)
