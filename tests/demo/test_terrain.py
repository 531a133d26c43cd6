"""The procedural terrain: determinism, craters, rocks, ripples, albedo."""

from __future__ import annotations

import numpy as np
import pytest

from rovermap.demo.terrain import DiskIndex, Terrain, hash_uniform
from rovermap.errors import InputError


def test_deterministic_from_seed() -> None:
    rng = np.random.default_rng(5)
    x, y = rng.uniform(-100, 100, (2, 500))
    a, b = Terrain(3, 256.0), Terrain(3, 256.0)
    za, aa = a.sample(x, y)
    zb, ab = b.sample(x, y)
    assert np.array_equal(za, zb) and np.array_equal(aa, ab)
    zc = Terrain(4, 256.0).height(x, y)
    assert not np.allclose(za, zc)


def test_pure_per_point() -> None:
    """A point's height does not depend on the other points evaluated with it."""
    t = Terrain(1, 512.0)
    x = np.linspace(-3, 3, 101)
    gx, gy = np.meshgrid(x + 40, x - 20)
    z = t.height(gx, gy)
    pick = np.random.default_rng(0).integers(0, gx.size, 15)
    alone = np.array([t.height(gx.flat[i], gy.flat[i]) for i in pick])
    np.testing.assert_allclose(alone, z.flat[pick], atol=1e-9)


def test_shapes_and_ranges() -> None:
    t = Terrain(0, 256.0)
    z = t.height(np.zeros((3, 4)), np.ones((3, 4)))
    assert z.shape == (3, 4)
    assert np.ndim(t.height(1.0, 2.0)) == 0
    a = t.albedo(np.linspace(-120, 120, 1000), np.linspace(120, -120, 1000))
    assert ((a >= 0) & (a <= 1)).all()
    with pytest.raises(InputError):
        Terrain(0, -1.0)


def test_craters_lower_inside_than_rims(terrain: Terrain) -> None:
    c = terrain.craters
    big = np.flatnonzero(c["diameter"] > 15)[:40]
    assert big.size >= 10
    ang = np.linspace(0, 2 * np.pi, 16, endpoint=False)
    raised = []
    for i in big:
        r = c["diameter"][i] / 2
        cx, cy = c["x"][i], c["y"][i]
        floor = terrain.height(cx, cy, rocks=False, ripples=False)
        rim = terrain.height(cx + r * np.sin(ang), cy + r * np.cos(ang), rocks=False,
                             ripples=False)
        far = terrain.height(cx + 2.5 * r * np.sin(ang), cy + 2.5 * r * np.cos(ang),
                             rocks=False, ripples=False)
        assert floor < np.median(rim) - 0.03 * r, f"crater {i} (D={2 * r:.0f} m)"
        raised.append(np.median(rim) - np.median(far))
    assert np.median(raised) > 0  # raised rims (ejecta fade outward)


def test_named_craters_present(terrain: Terrain) -> None:
    names = {c["name"] for c in terrain.named_craters}
    assert {"Eagle", "Fram", "Endurance", "Victoria"} <= names
    d = terrain.craters["diameter"]
    assert d.max() >= 400  # Victoria
    # power law: many more small craters than large ones
    assert (d < 2).sum() > 5 * (d > 10).sum()


def test_rocks_resolvable_at_2cm(terrain: Terrain) -> None:
    rk = terrain.rocks_in(-100, -100, 100, 100)
    assert rk["x"].size > 1000
    d = 2 * rk["a"]
    assert d.min() >= 0.1 - 1e-9 and d.max() <= 1.5 + 1e-9
    assert (d < 0.3).sum() > 3 * (d > 0.5).sum()  # many small
    order = np.argsort(-rk["h"])[:5].tolist() + np.argsort(rk["h"])[:5].tolist()
    for i in order:
        x0, y0, a, h = rk["x"][i], rk["y"][i], rk["a"][i], rk["h"][i]
        g = np.arange(-2 * a, 2 * a + 1e-9, 0.02)
        gx, gy = np.meshgrid(x0 + g, y0 + g)
        with_r = terrain.height(gx, gy)
        without = terrain.height(gx, gy, rocks=False)
        bump = with_r - without
        assert bump.max() == pytest.approx(h, rel=0.1, abs=0.005)
        # the rock is seen by many 2 cm pixels and stands out of the ground's roughness
        assert (bump > 0.3 * h).sum() >= 5
        centre = terrain.height(x0, y0)
        ring = terrain.height(x0 + 1.5 * a * np.cos(np.arange(8)), y0 + 1.5 * a
                              * np.sin(np.arange(8)))
        assert centre - np.median(ring) > 0.5 * h


def test_rock_albedo_differs_from_ground(terrain: Terrain) -> None:
    rk = terrain.rocks_in(-50, -50, 50, 50)
    i = np.argmax(rk["a"])
    on = terrain.albedo(rk["x"][i], rk["y"][i])
    assert on == pytest.approx(rk["albedo"][i], abs=0.02)


def test_ripples_periodic(terrain: Terrain) -> None:
    x = np.arange(0, 60, 0.05) + 300
    y = np.full_like(x, 300.0)
    with_r = terrain.height(x, y, rocks=False)
    without = terrain.height(x, y, rocks=False, ripples=False)
    rip = with_r - without
    assert rip.std() > 0.005
    spec = np.abs(np.fft.rfft(rip - rip.mean()))
    lam = 1 / np.fft.rfftfreq(rip.size, 0.05)[1:][np.argmax(spec[1:])]
    assert 2.0 < lam < 8.0


def test_navcam_patch_in_blocks(terrain: Terrain) -> None:
    """A 30 x 30 m patch at 2 cm (2.25 M points, several blocks) evaluates like its pieces."""
    x = np.arange(-15, 15, 0.02)
    gx, gy = np.meshgrid(x + 120, x - 80)
    z = terrain.height(gx, gy)
    assert z.shape == (1500, 1500) and np.isfinite(z).all()
    np.testing.assert_allclose(terrain.height(gx[700:710], gy[700:710]), z[700:710], atol=1e-9)


def test_hash_uniform_independent() -> None:
    u = hash_uniform(1, np.arange(100_000))
    assert abs(u.mean() - 0.5) < 0.01
    assert abs(np.corrcoef(u[:-1], u[1:])[0, 1]) < 0.02


def test_disk_index_matches_brute_force() -> None:
    rng = np.random.default_rng(2)
    cx, cy = rng.uniform(-50, 50, (2, 200))
    r = rng.uniform(0.5, 8, 200)
    ix = DiskIndex(cx, cy, r, 4.0)
    px, py = rng.uniform(-60, 60, (2, 3000))
    p, d = ix.pairs(px, py)
    inside = np.hypot(px[p] - cx[d], py[p] - cy[d]) < r[d]
    got = set(zip(p[inside].tolist(), d[inside].tolist(), strict=True))
    brute = np.hypot(px[:, None] - cx[None], py[:, None] - cy[None]) < r[None]
    want = set(zip(*np.nonzero(brute), strict=True))
    assert got == {(int(a), int(b)) for a, b in want}
