"""The -opt variants of MEIRL (docs/protocol.md section 12)."""

from __future__ import annotations

import dataclasses

import numpy as np
import pytest

from irl_bench.algorithms import _meirl_jit as jit
from irl_bench.algorithms import _meirl_math as mm
from irl_bench.algorithms import get
from irl_bench.algorithms import meirl_opt as mo
from irl_bench.algorithms.meirl import MEIRLEM, MEIRLDet, MEIRLUnif
from irl_bench.envs import make_mdp
from irl_bench.experts.sampling import generate_demonstrations

M, P, D = 4, 5, 9


@pytest.fixture(scope="module")
def mdp():
    return make_mdp("Grid16-seed140")


@pytest.fixture(scope="module")
def demos(mdp):
    return generate_demonstrations(mdp, "myopic", 10, rng=np.random.default_rng(11))


@pytest.fixture(scope="module")
def stats(mdp, demos):
    return mo.counts(mdp, demos)


def _point(rng: np.random.Generator) -> dict[str, np.ndarray]:
    return {
        "theta": rng.standard_normal(D),
        "alpha": rng.uniform(0.0, 1.0, (M, P)),
        "beta": rng.uniform(0.0, 2.0, M),
        "sigma2": rng.uniform(0.05, 1.0, M),
        "phi": np.stack([rng.standard_normal(M), rng.uniform(0.05, 1.0, M)], axis=1),
    }


CASES = {
    "det": (mm.det_layout(M, P, D), lambda s, q: mo.det_objective(s, q)),
    "unif": (mm.unif_layout(M, D), lambda s, q: mo.unif_objective(s, q)),
    "em": (mm.em_layout(M, P, D), lambda s, q: mo.em_objective(s, q, mo.quadrature(8))),
}


@pytest.mark.parametrize("kind", sorted(CASES))
def test_gradient_matches_central_differences(kind, stats):
    layout, fun = CASES[kind]
    point = _point(np.random.default_rng(3))
    x = layout.pack({b.name: point[b.name] for b in layout.blocks})[0]

    def value(x: np.ndarray) -> float:
        return fun(stats, {k: v[0] for k, v in layout.views(x[None]).items()})[0]

    _, grads = fun(stats, {k: v[0] for k, v in layout.views(x[None]).items()})
    analytic = layout.pack(grads)[0]
    numeric = np.empty_like(x)
    for k in range(x.size):
        h = 1e-5 * max(1.0, abs(x[k]))
        up, down = x.copy(), x.copy()
        up[k] += h
        down[k] -= h
        numeric[k] = (value(up) - value(down)) / (2 * h)
    np.testing.assert_allclose(analytic, numeric, rtol=1e-6, atol=1e-6 * np.abs(numeric).max())


@pytest.mark.parametrize("kind", ["det", "unif"])
def test_full_batch_is_the_sum_of_the_paper_objectives_with_exact_log_z(kind, mdp, demos, stats):
    """Value and gradient equal the sum over data points of section 3's per-point terms."""
    layout, fun = CASES[kind]
    paper = mm.det_objective if kind == "det" else mm.unif_objective
    point = _point(np.random.default_rng(4))
    x = layout.pack({b.name: point[b.name] for b in layout.blocks})
    data = mm.data_tensors(mdp, demos)
    n = data.n_demos
    batch = mm.gather(data, np.arange(n), mm.log_weights(None, mdp.n_actions, n))
    grad = np.zeros((n, x.shape[1]))
    per_point = paper(layout, np.repeat(x, n, axis=0), batch, grad)
    value, grads = fun(stats, {k: v[0] for k, v in layout.views(x).items()})
    assert value == pytest.approx(per_point.sum(), rel=1e-12)
    np.testing.assert_allclose(layout.pack(grads)[0], grad.sum(axis=0), rtol=1e-10, atol=1e-9)


def test_em_quadrature_is_the_expectation_of_the_paper_estimate(mdp, demos, stats):
    """The quadrature ELBO is the mean of section 3.4's Monte Carlo estimate: eight
    independent estimates average to it within four standard errors."""
    layout, fun = CASES["em"]
    point = _point(np.random.default_rng(5))
    x = layout.pack({b.name: point[b.name] for b in layout.blocks})
    exact = fun(stats, {k: v[0] for k, v in layout.views(x).items()})[0]
    exact_fine = mo.em_objective(stats, {k: v[0] for k, v in layout.views(x).items()},
                                 mo.quadrature(60))[0]  # fmt: skip
    assert exact == pytest.approx(exact_fine, abs=1e-6)
    data = mm.data_tensors(mdp, demos)
    n = data.n_demos
    xs = np.repeat(x, n, axis=0)
    rng = np.random.default_rng(6)
    estimates = []
    for _ in range(8):  # 8 independent estimates, 500 draws per data point each
        eps = rng.standard_normal((n, demos.horizon, 500))
        batch = mm.gather(data, np.arange(n), mm.log_weights(None, mdp.n_actions, n), eps)
        estimates.append(mm.em_objective(layout, xs, batch, np.zeros_like(xs)).sum())
    mean, se = np.mean(estimates), np.std(estimates, ddof=1) / np.sqrt(len(estimates))
    assert se < 1e-3 * abs(exact)
    assert abs(mean - exact) < 4.0 * se


@pytest.mark.parametrize("name", ["meirl-det-opt", "meirl-unif-opt", "meirl-em-opt"])
@pytest.mark.slow  # over a second: the default suite stays under 90 s
def test_registered_deterministic_and_bounded(name, mdp, demos):
    cls = get(name)
    algo = cls()
    a = algo.fit(mdp, demos, rng=np.random.default_rng(7))
    b = algo.fit(mdp, demos, rng=np.random.default_rng(7))
    c = algo.fit(mdp, demos, rng=np.random.default_rng(8))
    np.testing.assert_array_equal(a.theta, b.theta)
    assert not np.array_equal(a.theta, c.theta)
    layout = algo.layout(M, P, D)
    x = layout.pack({"theta": a.theta, **{k: a.params[k] for k in layout.slices() if k != "theta"}})
    assert np.all(x[0] >= layout.lower_bounds())
    assert a.params["best_objective"] == max(a.params["start_objectives"])


def test_det_opt_beats_the_paper_fit_on_the_exact_objective(mdp, demos, stats):
    paper = MEIRLDet().fit(mdp, demos, rng=np.random.default_rng(9))
    opt = mo.MEIRLDetOpt().fit(mdp, demos, rng=np.random.default_rng(9))
    at_paper = mo.det_objective(stats, {"theta": paper.theta, "alpha": paper.params["alpha"]})
    at_opt = mo.det_objective(stats, {"theta": opt.theta, "alpha": opt.params["alpha"]})
    assert at_opt[0] > at_paper[0] + 1.0
    assert at_opt[0] == pytest.approx(opt.params["best_objective"], rel=1e-12)
    # a stationary point: the projected gradient per step is at the tolerance
    g = np.concatenate([at_opt[1]["theta"], at_opt[1]["alpha"].ravel()]) / stats.n_steps
    free = np.concatenate([np.ones(D, bool), opt.params["alpha"].ravel() > 0])
    assert np.abs(g[free]).max() < 1e-4
    assert all(opt.params["converged"])


@pytest.mark.parametrize(
    ("paper_cls", "opt_cls"),
    [(MEIRLUnif, mo.MEIRLUnifOpt), (MEIRLEM, mo.MEIRLEMOpt)],
    ids=["unif", "em"],
)
def test_unif_and_em_opt_beat_the_paper_fit(paper_cls, opt_cls, mdp, demos, stats):
    """The exact objective (EM: the ELBO with a 40-node quadrature) is higher at the
    variant's estimate than at the paper-exact estimate, on the same data."""
    kind = "unif" if paper_cls is MEIRLUnif else "em"
    layout, _ = CASES[kind]

    def exact(estimate) -> float:
        params = {"theta": estimate.theta, **estimate.params}
        point = {b.name: np.asarray(params[b.name]) for b in layout.blocks}
        if kind == "unif":
            return mo.unif_objective(stats, point)[0]
        return mo.em_objective(stats, point, mo.quadrature(40))[0]

    paper = paper_cls().fit(mdp, demos, rng=np.random.default_rng(9))
    opt = opt_cls().fit(mdp, demos, rng=np.random.default_rng(9))
    assert exact(opt) > exact(paper) + 1.0


def test_em_warm_start_and_settings(mdp, demos):
    cfg = mo.MEIRLEMOptConfig()
    assert cfg.n_starts == 0 and cfg.warm_start
    with pytest.raises(ValueError, match="n_starts must be at least 1"):
        mo.MEIRLEMOptConfig(warm_start=False, n_starts=0)
    with pytest.raises(ValueError, match="n_nodes"):
        mo.MEIRLEMOptConfig(n_nodes=0)
    with pytest.raises(ValueError, match="gtol"):
        mo.MEIRLDetOptConfig(gtol=0.0)
    one = mo.MEIRLEMOpt(dataclasses.replace(cfg, n_starts=1, max_iter=20))
    est = one.fit(mdp, demos, rng=np.random.default_rng(1))
    assert len(est.params["start_objectives"]) == 2  # one random start and the warm start


COMPILED = {
    "det": (mo.det_objective, jit.det_objective),
    "unif": (mo.unif_objective, jit.unif_objective),
    "em": (
        lambda s, q: mo.em_objective(s, q, mo.quadrature(6)),
        lambda s, q: jit.em_objective(s, q, mo.quadrature(6)),
    ),
}


@pytest.mark.parametrize("env", ["Grid16-seed140", "Garnet-seed0", "ObjectWorld-seed0"])
@pytest.mark.parametrize("kind", sorted(COMPILED))
def test_compiled_objective_equals_the_numpy_statement(kind, env):
    """The compiled pass (``_meirl_jit``) sums in another order: equal to 1e-12 relative."""
    model = make_mdp(env)
    data = generate_demonstrations(model, "boltzmann", 10, rng=np.random.default_rng(4))
    counted = mo.counts(model, data)
    m, p, d = data.n_experts, counted.eta.shape[1], counted.phi.shape[2]
    reference, compiled = COMPILED[kind]
    rng = np.random.default_rng(8)
    for scale in (0.1, 1.0, 30.0):  # up to betas far beyond exp's range without the shift
        point = {
            "theta": scale * rng.standard_normal(d),
            "alpha": scale * rng.uniform(0.0, 1.0, (m, p)),
            "beta": scale * rng.uniform(0.0, 2.0, m),
            "sigma2": rng.uniform(0.05, 1.0, m),
            "phi": np.stack([rng.standard_normal(m), rng.uniform(0.05, 1.0, m)], axis=1),
        }
        want, want_grads = reference(counted, point)
        got, got_grads = compiled(counted, point)
        assert np.isfinite(got)
        assert got == pytest.approx(want, rel=1e-12)
        assert got_grads.keys() == want_grads.keys()
        for name, grad in want_grads.items():
            atol = 1e-12 * np.abs(grad).max()
            np.testing.assert_allclose(got_grads[name], grad, rtol=0, atol=atol)


@pytest.mark.parametrize("name", ["meirl-det-opt", "meirl-unif-opt"])
def test_compiled_fit_matches_the_numpy_fit(name, mdp, demos, monkeypatch):
    """Det and Unif converge (``gtol``): the same optimum by either evaluation."""
    algo = get(name)()
    compiled = algo.fit(mdp, demos, rng=np.random.default_rng(6))
    monkeypatch.setattr(mo._MEIRLOpt, "compiled", False)
    reference = algo.fit(mdp, demos, rng=np.random.default_rng(6))
    assert compiled.params["best_objective"] == pytest.approx(
        reference.params["best_objective"], rel=1e-12
    )
    np.testing.assert_allclose(
        compiled.theta, reference.theta, rtol=0, atol=1e-7 * np.abs(reference.theta).max()
    )


def test_compiled_em_fit_follows_the_numpy_fit(mdp, demos, monkeypatch):
    """The ELBO has no maximiser (section 12): both runs climb for ``max_iter`` steps along
    its unbounded direction, where rounding differences grow; they end at the same ELBO to
    1e-6 and the same direction of ``theta``."""
    algo = get("meirl-em-opt")()
    compiled = algo.fit(mdp, demos, rng=np.random.default_rng(6))
    monkeypatch.setattr(mo._MEIRLOpt, "compiled", False)
    reference = algo.fit(mdp, demos, rng=np.random.default_rng(6))
    assert compiled.params["n_iter"] == reference.params["n_iter"]
    assert compiled.params["best_objective"] == pytest.approx(
        reference.params["best_objective"], rel=1e-6
    )
    cosine = compiled.theta @ reference.theta
    cosine /= np.linalg.norm(compiled.theta) * np.linalg.norm(reference.theta)
    assert cosine > 1 - 1e-4
