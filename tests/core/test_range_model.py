"""Tests of camsensor.core.range_model. Every numeric assertion names its oracle and tolerance."""

import json

import numpy as np
import pytest

from camsensor.core.range_model import GroupSigma, RangeModel, fit_range_model

A_TRUE, B_TRUE = -0.25, 0.45          # px/m, px: known truth, positive over 0.5-1.6 m


def _groups(rng, f, centres=(0.75, 1.05, 1.35), half_width=0.15, n=1000, f_v=None):
    """Known-truth groups: each corner at a uniform range in its band, Gaussian (u, v)
    residuals with sigma_u = f(range), sigma_v = f_v(range) (default f)."""
    f_v = f_v or f
    out = []
    for i, c in enumerate(centres):
        r = rng.uniform(c - half_width, c + half_width, n)
        res = rng.standard_normal((n, 2)) * np.c_[f(r), f_v(r)]
        out.append(GroupSigma.from_residuals(f"band{i}", res, r))
    return out


def _linear(r):
    return A_TRUE * r + B_TRUE


def test_truth_recovery_coverage_of_95pct_intervals():
    # Oracle: known truth. 100 seeded repetitions of 3 groups x 1000 corners; a 95% interval
    # should cover the truth in ~95% of runs; binomial sd 2.2%; the brief's window [88%, 99%].
    hit_a = hit_b = 0
    for k in range(100):
        m = fit_range_model(_groups(np.random.default_rng(k), _linear))
        hit_a += m.ci95["a"][0] <= A_TRUE <= m.ci95["a"][1]
        hit_b += m.ci95["b"][0] <= B_TRUE <= m.ci95["b"][1]
    assert 88 <= hit_a <= 99, hit_a
    assert 88 <= hit_b <= 99, hit_b


def test_truth_recovery_one_seeded_case():
    # Oracle: known truth, within the fit's own 95% intervals.
    m = fit_range_model(_groups(np.random.default_rng(42), _linear))
    assert m.form == "linear"
    assert m.ci95["a"][0] <= A_TRUE <= m.ci95["a"][1]
    assert m.ci95["b"][0] <= B_TRUE <= m.ci95["b"][1]
    assert m.a_stderr > 0 and m.b_stderr > 0
    assert m.r2 > 0.9
    assert m.valid_range_m[0] == pytest.approx(0.6, abs=0.01)   # observed range edges
    assert m.valid_range_m[1] == pytest.approx(1.5, abs=0.01)
    assert m.params == {"a_px_per_m": m.a_px_per_m, "b_px": m.b_px}
    forms = [a["form"] for a in m.alternatives]
    assert sorted(forms) == ["constant", "inverse", "linear", "quadratic"]
    quad = next(a for a in m.alternatives if a["form"] == "quadratic")
    assert "skipped" in quad                               # 3 groups only
    lin = next(a for a in m.alternatives if a["form"] == "linear")
    for key in ("params", "stderr", "aic", "formula", "sigma_at_valid_range_px", "rank"):
        assert key in lin
    assert lin["formula"].startswith("sigma(r) = ") and "[px, r in m]" in lin["formula"]


def test_band95_contains_true_line():
    # Oracle: known truth; the 95% confidence band of the fit at 50 ranges over the valid range.
    m = fit_range_model(_groups(np.random.default_rng(42), _linear))
    r = np.linspace(*m.valid_range_m, 50)
    lo, hi = m.band95(r)
    assert np.all(lo <= _linear(r)) and np.all(_linear(r) <= hi)
    assert np.all(lo <= m.sigma_px(r) + 1e-12) and np.all(m.sigma_px(r) <= hi + 1e-12)


def test_paper_printed_fit_never_gives_nonpositive_sigma():
    # Published value (Wu & Zhang sec. 4.4): a = -0.0031 px/cm = -0.31 px/m, b = 0.3671 px;
    # it reaches 0 at 0.3671 / 0.31 = 1.184 m, inside the paper's data (0.6-1.5 m).
    m0 = RangeModel.from_params("linear", {"a_px_per_m": -0.31, "b_px": 0.3671}, (0.6, 1.5))
    m = RangeModel.from_dict(json.loads(json.dumps(m0.to_dict(), allow_nan=False)))
    r = np.linspace(0.6, 1.5, 901)
    assert np.all(m.sigma_px(r) > 0)
    assert np.all(m.sigma_px(np.linspace(0.0, 10.0, 101)) > 0)     # outside too (clamped)
    assert np.all(np.linalg.eigvalsh(m.R_px2(r)) > 0)              # R positive definite
    assert m.warnings and "1.18 m" in m.warnings[0] and "floored" in m.warnings[0]
    # Identity: at 0.6 m the line itself is 0.3671 - 0.186 = 0.1811 px (above the floor).
    assert float(m.sigma_px(0.6)) == pytest.approx(0.1811, abs=1e-12)


def test_outside_valid_range_holds_edge_value():
    m = fit_range_model(_groups(np.random.default_rng(1), _linear))
    lo, hi = m.valid_range_m
    assert float(m.sigma_px(0.1)) == float(m.sigma_px(lo))
    assert float(m.sigma_px(9.0)) == float(m.sigma_px(hi))
    with pytest.raises(ValueError):
        m.sigma_px(float("nan"))


def test_fitted_line_crossing_zero_inside_data_is_floored_with_warning():
    # Three groups whose straight line reaches 0 at 1.2 m, with data observed up to 1.5 m.
    groups = [GroupSigma("near", 0.7, 0.25, 0.005, 1000, 0.6, 0.8),
              GroupSigma("mid", 0.95, 0.125, 0.005, 1000, 0.8, 1.1),
              GroupSigma("far", 1.15, 0.025, 0.005, 1000, 1.1, 1.5)]
    m = fit_range_model(groups)
    # Oracle: hand computation. Exact line through the points: a = -0.5 px/m, b = 0.6 px.
    assert m.a_px_per_m == pytest.approx(-0.5, abs=1e-9)
    assert m.b_px == pytest.approx(0.6, abs=1e-9)
    assert m.floor_px == pytest.approx(0.0125, abs=1e-12)   # default: half the smallest group sigma
    assert any("reaches 0 px at 1.20 m" in w for w in m.warnings)
    r = np.linspace(0.0, 3.0, 301)
    assert np.all(m.sigma_px(r) >= m.floor_px)
    assert float(m.sigma_px(1.4)) == m.floor_px
    line = next(a for a in m.alternatives if a["form"] == "linear")
    assert line["positive_in_valid_range"] is False
    assert line["sigma_at_valid_range_px"][1] == pytest.approx(-0.15, abs=1e-9)   # 0.6 - 0.5*1.5


def test_aic_picks_constant_for_constant_truth():
    # Oracle: known truth sigma = 0.2 px at every range (4 groups). Either AIC prefers the
    # constant, or the linear slope's 95% interval contains 0.
    m = fit_range_model(_groups(np.random.default_rng(5), lambda r: 0.2 + 0 * r, centres=(0.6, 0.9, 1.2, 1.5)),
                        form="auto")
    fitted = {a["form"]: a for a in m.alternatives if "skipped" not in a}
    assert set(fitted) == {"constant", "inverse", "linear", "quadratic"}
    assert m.form == "constant" or m.ci95["a"][0] <= 0.0 <= m.ci95["a"][1]


def test_aic_picks_inverse_for_inverse_truth():
    # Oracle: known truth sigma = 0.05 + 0.2 / r px over 0.4-3.2 m (scale-pyramid-like).
    def inv(r):
        return 0.05 + 0.2 / r
    m = fit_range_model(_groups(np.random.default_rng(6), inv, centres=(0.4, 0.8, 1.6, 3.2), half_width=0.05,
                                n=2000), form="auto")
    assert m.form == "inverse"
    ranks = {a["form"]: a.get("rank") for a in m.alternatives}
    assert ranks["inverse"] == 1
    lin = next(a for a in m.alternatives if a["form"] == "linear")
    assert lin["delta_aic"] > 10            # a clear case, not a coin toss
    assert m.params["c0_px"] == pytest.approx(0.05, abs=0.02)
    assert m.params["c1_px_m"] == pytest.approx(0.2, abs=0.02)
    # The paper's linear a, b are still reported beside the chosen form.
    assert m.a_px_per_m < 0 and m.b_px > 0


def test_round_trip_restores_behaviour_exactly():
    m = fit_range_model(_groups(np.random.default_rng(7), _linear, f_v=lambda r: 0.8 * _linear(r)))
    d = json.loads(json.dumps(m.to_dict(), allow_nan=False))        # JSON-safe (no NaN)
    m2 = RangeModel.from_dict(d)
    r = np.linspace(0.0, 2.0, 77)
    assert np.array_equal(m.sigma_px(r), m2.sigma_px(r))          # identity, bit for bit
    assert np.array_equal(m.R_px2(r), m2.R_px2(r))
    assert np.array_equal(m.R_px2(r, per_axis=True), m2.R_px2(r, per_axis=True))
    assert all(np.array_equal(x, y) for x, y in zip(m.band95(r), m2.band95(r)))
    assert m2.to_dict() == d


def test_R_px2_shape_and_per_axis_fits():
    # Oracle: known truth sigma_u = a r + b, sigma_v = 0.8 (a r + b); eq. 21 structure.
    m = fit_range_model(_groups(np.random.default_rng(8), _linear, f_v=lambda r: 0.8 * _linear(r)))
    R = m.R_px2(np.array([[0.7, 1.0, 1.3], [0.8, 0.9, 1.1]]))
    assert R.shape == (2, 3, 2, 2)
    s = m.sigma_px(0.7)
    assert R[0, 0] == pytest.approx(np.diag([s * s, s * s]), rel=1e-12)   # identity up to round-off
    assert set(m.per_axis) == {"u", "v"}
    u, v = m.per_axis["u"], m.per_axis["v"]
    assert u.ci95["a"][0] <= A_TRUE <= u.ci95["a"][1]
    assert v.ci95["a"][0] <= 0.8 * A_TRUE <= v.ci95["a"][1]
    Rp = m.R_px2(1.0, per_axis=True)
    assert Rp.shape == (2, 2) and Rp[0, 1] == Rp[1, 0] == 0.0
    assert Rp[0, 0] == pytest.approx(float(u.sigma_px(1.0)) ** 2, rel=1e-12)
    assert Rp[1, 1] == pytest.approx(float(v.sigma_px(1.0)) ** 2, rel=1e-12)
    assert Rp[1, 1] < Rp[0, 0]


def test_group_sigma_from_residuals_stderr():
    # Oracle: the Gaussian formula se(s) = s / sqrt(2 dof) (dof = n-1 per axis, 2(n-1) pooled),
    # and for Gaussian data the kurtosis-based estimate agrees within 10%.
    rng = np.random.default_rng(9)
    res = rng.standard_normal((4000, 2)) * [0.3, 0.2]
    r = rng.uniform(0.6, 0.9, 4000)
    g = GroupSigma.from_residuals("60-90cm", res, r)
    su, sv = res.std(axis=0, ddof=1)
    assert g.sigma_u_px == pytest.approx(su) and g.sigma_v_px == pytest.approx(sv)
    assert g.sigma_px == pytest.approx(np.sqrt((su ** 2 + sv ** 2) / 2), rel=1e-12)
    assert g.sigma_stderr_px == pytest.approx(g.sigma_px / np.sqrt(4 * 3999), rel=1e-12)
    assert g.sigma_u_stderr_px == pytest.approx(su / np.sqrt(2 * 3999), rel=1e-12)
    gm = GroupSigma.from_residuals("60-90cm", res, r, stderr="moments")
    assert gm.sigma_u_stderr_px == pytest.approx(g.sigma_u_stderr_px, rel=0.10)
    assert g.range_lo_m == pytest.approx(r.min()) and g.range_m == pytest.approx(r.mean())
    assert GroupSigma.from_dict(g.to_dict()) == g


def test_few_groups_and_bad_input():
    with pytest.raises(ValueError, match="no range groups"):
        fit_range_model([])
    one = fit_range_model([GroupSigma("only", 1.0, 0.3, 0.01, 500, 0.8, 1.2)])
    assert one.form == "constant" and float(one.sigma_px(5.0)) == pytest.approx(0.3)
    assert any("one range group: sigma is constant" in n for n in one.notes)
    assert one.a_stderr is None and one.ci95["a"] is None and one.r2 is None
    json.dumps(one.to_dict(), allow_nan=False)
    two = fit_range_model([GroupSigma("a", 0.8, 0.3, 0.01, 500), GroupSigma("b", 1.2, 0.2, 0.01, 500)],
                          form="linear")
    assert two.a_px_per_m == pytest.approx(-0.25) and two.fit["dof"] == 0   # exact through 2 points
    with pytest.raises(ValueError, match="quadratic"):
        fit_range_model(_groups(np.random.default_rng(1), _linear), form="quadratic")
    with pytest.raises(ValueError, match="sigma_px"):
        fit_range_model([GroupSigma("zero", 1.0, 0.0, 0.01, 500)])
    with pytest.raises(ValueError):
        fit_range_model([GroupSigma("neg", -1.0, 0.2, 0.01, 500)])
    with pytest.raises(ValueError):
        fit_range_model(_groups(np.random.default_rng(1), _linear), form="cubic")


def test_error_scale_choices():
    # "known" never inflates; "birge" only inflates (factor >= 1); "chi2" uses the t quantile.
    gs = _groups(np.random.default_rng(10), _linear)
    known, birge, chi2 = (fit_range_model(gs, error_scale=e) for e in ("known", "birge", "chi2"))
    assert known.fit["scale_factor"] == 1.0 and birge.fit["scale_factor"] >= 1.0
    assert birge.a_stderr >= known.a_stderr
    assert chi2.ci_quantile == pytest.approx(12.7062, abs=1e-3)     # t(0.975, 1 dof), tables
    assert known.ci_quantile == pytest.approx(1.95996, abs=1e-5)


def test_paper_printed_covariances_do_not_give_the_printed_fit():
    # Published values (Wu & Zhang, Figs. 6-8): per-axis sigmas 0.4240/0.4214, 0.2938/0.2990,
    # 0.1319/0.1591 px for 60-90, 90-120, 120-150 cm, 40 images x 35 corners = 1400 per band.
    # DESIGN's erratum: they do not give the printed a = -0.31 px/m. Our fit: a ~ -0.47 px/m,
    # and the printed slope lies outside its 95% interval.
    su, sv = [0.4240, 0.2938, 0.1319], [0.4214, 0.2990, 0.1591]
    groups = []
    for c, a, b in zip((0.75, 1.05, 1.35), su, sv):
        s = float(np.sqrt((a * a + b * b) / 2))
        groups.append(GroupSigma(f"{c:.2f}m", c, s, s / np.sqrt(4 * 1399), 1400, c - 0.15, c + 0.15, a, b))
    m = fit_range_model(groups)
    assert -0.52 < m.a_px_per_m < -0.42
    assert not (m.ci95["a"][0] <= -0.31 <= m.ci95["a"][1])
    assert np.all(m.sigma_px(np.linspace(0.6, 1.5, 91)) > 0) and not m.warnings
    assert m.per_axis["u"].a_px_per_m < m.per_axis["v"].a_px_per_m < 0   # u falls faster (Fig. 10)


def test_qaic_penalises_two_per_parameter():
    # Oracle: QAIC = chi2 / c-hat + 2k (Burnham & Anderson 2002, eq. 6.1 with c-hat = 1 here: the
    # most general form fits exactly). Exactly linear groups whose constant fit costs chi2 ~3.5:
    # with 2 per parameter the constant is 1.5 QAIC above the linear, inside the parsimony window
    # of 2, so it is preferred; a penalty of 1 per parameter would put it 2.5 above and pick linear.
    r = np.array([0.6, 0.8, 1.0, 1.2, 1.4])
    slope = np.sqrt(3.5e-4 / np.sum((r - r.mean()) ** 2))
    groups = [GroupSigma(f"g{i}", float(x), float(0.3 + slope * (x - 1.0)), 0.01, 1000) for i, x in enumerate(r)]
    m = fit_range_model(groups, form="auto", per_axis=False)
    alt = {a["form"]: a for a in m.alternatives}
    assert m.fit["c_hat"] == 1.0 and alt["linear"]["rank"] == 1
    assert 3.0 < alt["constant"]["chi2"] < 4.0
    assert alt["constant"]["delta_qaic"] == pytest.approx(alt["constant"]["chi2"] - alt["linear"]["chi2"] - 2.0)
    assert m.form == "constant" and m.fit["form_choice"] == "QAIC" and not m.fit["forced"]
    forced = fit_range_model(groups, form="linear", per_axis=False)
    assert forced.form == "linear" and forced.fit["forced"] and any("forced" in n for n in forced.notes)
