"""Neighbour lists against brute force (initially, after motion and after a rebuild), for both
builders (the host cell list and jax-md's), and the two against each other."""

import dataclasses
import functools

import jax
import jax.numpy as jnp
import numpy as np
import pytest

from helpers import make_scene
from jaxslosh.sph.integrate import make_system
from jaxslosh.sph.neighbors import BUILDERS, default_builder


def _system(builder, **numerics):
    system = make_system(make_scene(numerics=numerics) if numerics else make_scene())
    return dataclasses.replace(system,
                               neighbors=dataclasses.replace(system.neighbors, builder=builder))


def _pairs_from_list(idx, n):
    idx = np.asarray(idx)
    pairs = set()
    for i in range(idx.shape[0]):
        for j in idx[i]:
            if j < n:
                pairs.add((i, int(j)))
    return pairs


def _brute_pairs(pos, cutoff):
    pos = np.asarray(pos)
    d2 = np.sum((pos[:, None] - pos[None]) ** 2, axis=-1)
    i, j = np.nonzero((d2 < cutoff**2) & ~np.eye(len(pos), dtype=bool))
    return set(zip(i.tolist(), j.tolist(), strict=True))


WENDLAND = {"kernel": "wendland_c2", "h_over_dx": 1.3}   # support 2h: a list radius of 2.95 dx


@pytest.mark.parametrize("kernel", ["gaussian_c1", "wendland_c2"])
@pytest.mark.parametrize("builder", BUILDERS)
def test_neighbor_list_contains_every_interacting_pair(builder, kernel):
    system = _system(builder, **(WENDLAND if kernel == "wendland_c2" else {}))
    assert system.neighbors.cutoff == pytest.approx(system.scene.kernel_support)
    ns = system.neighbors
    pos = system.all_positions(system.initial_position)
    n = pos.shape[0]
    nbrs = ns.allocate(pos)
    listed = _pairs_from_list(nbrs.idx, n)
    # Every pair within the cutoff is listed, and every listed pair is within cutoff + skin.
    assert _brute_pairs(pos, ns.cutoff) <= listed
    assert listed <= _brute_pairs(pos, ns.cutoff + ns.skin + 1e-12)

    # Move the fluid by less than skin / 2: no rebuild, still complete within the cutoff.
    rng = np.random.default_rng(1)
    nf = system.n_fluid
    small = jnp.asarray(rng.uniform(-1, 1, (nf, 2)) * 0.3 * ns.skin / np.sqrt(2))
    pos2 = system.all_positions(system.initial_position + small)
    nbrs2, rebuilt2 = jax.jit(ns.update)(pos2, nbrs)
    assert not bool(rebuilt2)
    assert np.array_equal(np.asarray(nbrs2.reference_position), np.asarray(nbrs.reference_position))
    assert _brute_pairs(pos2, ns.cutoff) <= _pairs_from_list(nbrs2.idx, n)

    # Move by more than skin / 2: rebuilt, and exact within cutoff + skin again.
    # The random move crowds some particles: a list with twice the slots has room for them,
    # so the rebuild must not overflow and the check below always runs.
    big = jnp.asarray(rng.uniform(-1, 1, (nf, 2)) * 1.5 * ns.skin)
    pos3 = system.all_positions(system.initial_position + big)
    roomy = ns.allocate(pos, 2 * int(nbrs.idx.shape[1]))
    nbrs3, rebuilt3 = jax.jit(ns.update)(pos3, roomy)
    assert bool(rebuilt3)
    assert not np.array_equal(np.asarray(nbrs3.reference_position),
                              np.asarray(nbrs.reference_position))
    assert not bool(nbrs3.did_buffer_overflow)
    listed3 = _pairs_from_list(nbrs3.idx, n)
    assert _brute_pairs(pos3, ns.cutoff) <= listed3
    assert listed3 <= _brute_pairs(pos3, ns.cutoff + ns.skin + 1e-12)


@pytest.mark.parametrize("builder", BUILDERS)
def test_a_new_list_has_room_for_a_disordered_liquid(builder):
    # The lattice's densest row at list radius R = 2.95 dx (the Wendland at h / dx = 1.3) sits
    # just inside a shell of neighbours at 3 dx; the liquid's first disorder brings them in.
    # 1.1 x the lattice's count overflows at once; the floor 1.15 pi R^2 / (sx sz) does not.
    import math

    from jaxslosh.sph.neighbors import DISORDERED_SHARE

    system = _system(builder, **WENDLAND)
    ns = system.neighbors
    sx, sz = system.spacing
    radius = ns.cutoff + ns.skin
    floor = math.ceil(DISORDERED_SHARE * math.pi * radius**2 / (sx * sz))
    pos = system.all_positions(system.initial_position)
    nbrs = ns.allocate(pos)
    assert nbrs.max_occupancy >= floor
    assert ns.new_capacity(pos) == nbrs.max_occupancy      # the sweep's memory estimate
    rng = np.random.default_rng(3)
    jitter = jnp.asarray(rng.uniform(-0.25, 0.25, (system.n_fluid, 2)) * np.array([sx, sz]))
    moved = system.all_positions(system.initial_position + jitter)
    rebuilt, did = jax.jit(ns.update)(moved, nbrs)
    assert bool(did) and not bool(rebuilt.did_buffer_overflow)
    lattice_sized = ns.allocate(pos, capacity=int(1.1 * _densest(ns, pos)), exact=True)
    assert bool(jax.jit(ns.update)(moved, lattice_sized)[0].did_buffer_overflow)


def _densest(ns, pos):
    """The lattice's densest row within the list radius (brute force)."""
    pos = np.asarray(pos)
    d2 = np.sum((pos[:, None] - pos[None]) ** 2, axis=-1)
    return int(np.max(np.sum(d2 < (ns.cutoff + ns.skin) ** 2, axis=1) - 1))


@pytest.mark.parametrize("builder", BUILDERS)
def test_overflow_is_flagged_not_silent(builder):
    system = _system(builder)
    ns = system.neighbors
    pos = system.all_positions(system.initial_position)
    full = ns.allocate(pos)
    assert not bool(full.did_buffer_overflow)
    short = ns.allocate(pos, full.idx.shape[1] - 20, exact=True)
    assert bool(short.did_buffer_overflow)
    # A rebuild inside jit into too few slots flags it too (and a fitting one does not).
    squeezed = system.all_positions(0.8 * system.initial_position)   # 1.56x denser fluid
    assert bool(jax.jit(ns.rebuild)(squeezed, full).did_buffer_overflow)
    assert not bool(jax.jit(ns.rebuild)(pos, full).did_buffer_overflow)


def test_host_cell_list_equals_jax_md_list():
    """The two builders give the same pairs in every row (orders differ) for a disordered
    state, one case and a batch of cases (built in one callback)."""
    cells, md = _system("cells").neighbors, _system("jax-md").neighbors
    system = _system("cells")
    rng = np.random.default_rng(3)
    moved = [system.all_positions(system.initial_position
                                  + jnp.asarray(rng.normal(0, 0.4, system.initial_position.shape)
                                                * system.scene.numerics.dx))
             for _ in range(3)]
    a, b = cells.allocate(moved[0]), md.allocate(moved[0])
    assert a.idx.shape == b.idx.shape
    np.testing.assert_array_equal(np.sort(np.asarray(a.idx), 1), np.sort(np.asarray(b.idx), 1))
    batch = cells.allocate_batch(jnp.stack(moved))
    for k, q in enumerate(moved):
        one = cells.allocate(q, batch.idx.shape[-1], exact=True)
        np.testing.assert_array_equal(np.asarray(batch.idx[k]), np.asarray(one.idx))
    # a batch of lists updated under vmap (as the engine's vmapped cases do): each case is
    # rebuilt from its own positions, in one callback, to the pairs jax-md finds
    shifted = jnp.stack(moved) + jnp.asarray([0.6 * cells.skin, 0.0])
    new, rebuilt = jax.jit(jax.vmap(cells.update))(shifted, batch)
    assert bool(jnp.all(rebuilt))
    n = shifted.shape[1]
    for k in range(3):
        assert _pairs_from_list(new.idx[k], n) == _pairs_from_list(md.allocate(shifted[k]).idx, n)


def test_builder_choice_from_the_environment(monkeypatch):
    monkeypatch.setenv("JAXSLOSH_NEIGHBORS", "jax-md")
    assert default_builder() == "jax-md"
    monkeypatch.setenv("JAXSLOSH_NEIGHBORS", "octree")
    with pytest.raises(ValueError, match="JAXSLOSH_NEIGHBORS='octree'.*'cells', 'jax-md'"):
        default_builder()
    monkeypatch.delenv("JAXSLOSH_NEIGHBORS")
    assert default_builder() == ("cells" if jax.default_backend() == "cpu" else "jax-md")


def test_cli_rejects_an_unknown_builder_before_compute(tmp_path):
    import os
    import subprocess
    import sys
    from pathlib import Path

    config = Path(__file__).parents[1] / "configs" / "small_amplitude.toml"
    env = {**os.environ, "JAXSLOSH_NEIGHBORS": "octree"}
    proc = subprocess.run([sys.executable, "-m", "jaxslosh", "run", str(config), "--out",
                           str(tmp_path)], capture_output=True, text=True, env=env, timeout=120)
    assert proc.returncode == 2
    assert proc.stderr.strip().splitlines() == [
        "jaxslosh: error: JAXSLOSH_NEIGHBORS='octree': allowed values are 'cells', 'jax-md'"]
    assert not (tmp_path / "results.h5").exists()


def test_a_run_with_the_jax_md_builder_equals_the_cells_run(tmp_path, monkeypatch):
    """The accelerator path (jax-md's cell list, all inside the jitted step, no host callback)
    gives the run of the default CPU path: a resonant surge from rest (0.3 s, dx = 0.025,
    float64; the lists are rebuilt 4 times), probe series to 1e-12 m and the 2 kPa sensor to
    1e-6 Pa (measured 2e-16 m and 2e-10 Pa: the two builders order a row's pairs
    differently, so the sums differ by float64 round-off)."""
    from jaxslosh.studies.run import run

    scene = make_scene(surge={"amplitude": 0.01, "frequency_ratio": 1.0, "start": "rest"},
                       sensors={"positions": [[0.0, 0.1]]}, run={"duration": 0.3})
    results = {}
    for builder in BUILDERS:
        monkeypatch.setenv("JAXSLOSH_NEIGHBORS", builder)
        results[builder] = run(scene, tmp_path / builder, progress=False, plot=False)
    cells, md = results["cells"], results["jax-md"]
    assert np.sum(cells.health["rebuilds"]) > 0 and np.sum(md.health["rebuilds"]) > 0
    np.testing.assert_allclose(md.elevation, cells.elevation, rtol=0, atol=1e-12)
    np.testing.assert_allclose(md.pressure, cells.pressure, rtol=0, atol=1e-6)   # Pa
    assert np.max(np.abs(cells.elevation)) > 1e-3     # the tank has sloshed (not still water)


@pytest.mark.parametrize("builder", BUILDERS)
def test_particles_outside_the_domain_keep_the_list_complete(builder):
    """Spray above an open tank's computational domain (jaxslosh.sph.neighbors): a pair of
    droplets 0.4 R apart 1 m above it, one just over its top edge within R of one just under
    it, and a pair 5 m up. Every pair within the cutoff is listed, before and after a rebuild
    at moved positions: spray out of the domain is not a fault of the lists."""
    system = _system(builder)
    ns = system.neighbors
    radius = ns.cutoff + ns.skin
    top = float(ns.box[1] - ns.offset[1])           # the domain's top, tank frame (m)
    pos = np.array(system.initial_position)
    order = np.argsort(pos[:, 1], kind="stable")[-6:]     # six from the top row
    pos[order] = [[0.3, top + 1.0], [0.3 + 0.4 * radius, top + 1.0],
                  [0.5, top + 0.3 * radius], [0.5 + 0.2 * radius, top - 0.3 * radius],
                  [0.6, top + 5.0], [0.6 + 0.5 * radius, top + 5.0 + 0.5 * radius]]
    assert not bool(np.all(ns.inside(jnp.asarray(pos[order]))))
    all_pos = system.all_positions(jnp.asarray(pos))
    n = all_pos.shape[0]
    nbrs = ns.allocate(all_pos)
    listed = _pairs_from_list(nbrs.idx, n)
    brute = _brute_pairs(all_pos, ns.cutoff)
    assert brute <= listed
    for a, b in ((0, 1), (2, 3), (4, 5)):          # the pairs outside are among them
        assert (int(order[a]), int(order[b])) in brute
    # the droplets fly on upwards by 2 skins: rebuilt, complete again
    moved = pos.copy()
    moved[order, 1] += 2.0 * ns.skin
    all_moved = system.all_positions(jnp.asarray(moved))
    nbrs2, rebuilt = jax.jit(ns.update)(all_moved, ns.allocate(all_pos, 2 * nbrs.idx.shape[1]))
    assert bool(rebuilt) and not bool(nbrs2.did_buffer_overflow)
    assert _brute_pairs(all_moved, ns.cutoff) <= _pairs_from_list(nbrs2.idx, n)


NO_JAX_MD = """
import sys
import jaxslosh
scene = jaxslosh.load_scene(sys.argv[1], {"numerics.dx": 0.08, "run.duration": 0.04})
jaxslosh.run(scene, out=sys.argv[2], progress=False, plot=False)
print("jax_md" in sys.modules)
"""


def test_a_cpu_run_does_not_import_jax_md_and_its_step_is_cacheable(tmp_path):
    """The host builder (the default on CPU) needs nothing of jax-md, whose import costs
    8-10 s of every process (docs/performance.md): a run in a fresh process leaves it
    unimported, and the jax-md builder imports it when asked (the run-equality test above).
    With the persistent compilation cache on (JAXSLOSH_CACHE_DIR), the step's program is
    written to it: the builder is an XLA custom call, not a host callback, which JAX would
    keep out of the cache."""
    import os
    import subprocess
    import sys
    from pathlib import Path

    config = Path(__file__).parents[1] / "configs" / "faltinsen_T1.3.toml"
    env = {k: v for k, v in os.environ.items() if k != "JAXSLOSH_NEIGHBORS"}
    env["JAXSLOSH_CACHE_DIR"] = str(tmp_path / "cache")
    proc = subprocess.run([sys.executable, "-c", NO_JAX_MD, str(config), str(tmp_path / "run")],
                          capture_output=True, text=True, timeout=300, env=env)
    assert proc.returncode == 0, proc.stderr[-2000:]
    assert proc.stdout.split()[-1] == "False"
    cached = [p.name for p in (tmp_path / "cache").glob("*/*")]
    assert any(name.startswith("jit_batch_chunk-") for name in cached), cached


@pytest.mark.parametrize("dtype", [np.float32, np.float64])
def test_the_xla_call_builds_the_host_builders_lists(dtype):
    """ffi_neighbor_list (the cell list called by XLA inside jit) against host_neighbor_list
    (the same numba code called from numpy): identical rows and densest counts, for one case
    and for a vmapped batch of three, in float32 and float64; a capacity below the densest
    row truncates the rows and reports the count (the overflow the driver recovers)."""
    from jaxslosh.sph.neighbors import ffi_neighbor_list, host_neighbor_list, make_neighbor_search

    search = make_neighbor_search(np.array([-0.05, -0.05]), np.array([1.05, 0.65]), h=0.013,
                                  skin=0.0035)
    rng = np.random.default_rng(3)
    q = (rng.uniform(0, 1, (3, 2000, 2)) * [1.0, 0.6] + search.offset).astype(dtype)
    for capacity in (60, 20):
        idx, densest = host_neighbor_list(q, search.grid, capacity)
        build = functools.partial(ffi_neighbor_list, grid=search.grid, capacity=capacity)
        one = jax.jit(build)(q[0])
        batch = jax.jit(jax.vmap(build))(q)
        np.testing.assert_array_equal(np.asarray(one[0]), idx[0])
        assert int(one[1]) == densest[0]
        np.testing.assert_array_equal(np.asarray(batch[0]), idx)
        np.testing.assert_array_equal(np.asarray(batch[1]), densest)
    assert densest.min() > 20          # the second capacity did overflow
