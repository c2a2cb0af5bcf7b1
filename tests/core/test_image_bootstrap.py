"""The image bootstrap and the overdispersion-aware form choice (core/image_bootstrap.py,
core/range_model.py with images=...). Data: core/synthetic_residuals.py, known truth with
each image's sigma drawn lognormal ~20% around sigma(range) (E[sigma_image^2] = sigma^2)."""

import numpy as np
import pytest

from camsensor.core.image_bootstrap import ImageSums, expanded_levels, group_sigma_px, resample_counts
from camsensor.core.range_model import GroupSigma, fit_range_model
from camsensor.core.synthetic_residuals import overdispersed_residuals

CENTRES = (0.6, 0.9, 1.2, 1.5)
CONST = lambda r: 0.3 + 0.0 * r           # noqa: E731
LINEAR = lambda r: 0.15 + 0.2 * r         # noqa: E731  clear slope: +0.18 px over 0.9 m


def _fit(f, seed, form="auto", **kw):
    smp = overdispersed_residuals(f, CENTRES, np.random.default_rng(seed), **kw)
    return smp, fit_range_model(smp.group_sigmas(), form=form, images=smp.image_sums(),
                                rng=np.random.default_rng(10_000 + seed), n_resamples=499)


def test_unit_weights_reproduce_group_sigma():
    # Oracle: an independent implementation, GroupSigma.from_residuals (centred, ddof 1), to 1e-12.
    smp = overdispersed_residuals(LINEAR, CENTRES, np.random.default_rng(0), images_per_group=5)
    sums = smp.image_sums()
    ones = np.ones(len(sums.image))
    for ax, attr in (("", "sigma_px"), ("_u", "sigma_u_px"), ("_v", "sigma_v_px")):
        direct = [getattr(g, attr) for g in smp.group_sigmas()]
        assert group_sigma_px(sums, ones, ax) == pytest.approx(direct, rel=1e-12)
    again = ImageSums.from_dict(sums.to_dict())
    assert group_sigma_px(again, ones) == pytest.approx(group_sigma_px(sums, ones), rel=1e-15)
    # resampling stays inside each session: every resample draws each session's m images m times
    W = resample_counts(sums.stratum, 50, np.random.default_rng(1))
    for s in set(sums.stratum):
        members = [i for i, x in enumerate(sums.stratum) if x == s]
        assert np.all(W[:, members].sum(axis=1) == len(members))


def test_expanded_percentile_levels():
    # Oracle: hand computation, n = 10: z' = sqrt(10/9) * t_(0.975, 9) = 1.05409 * 2.26216 = 2.38454,
    # Phi(-2.38454) = 0.00855 (tables); large n -> the plain 2.5 / 97.5 percentiles.
    lo, hi = expanded_levels(10)
    assert lo == pytest.approx(0.855, abs=0.002) and hi == pytest.approx(100 - 0.855, abs=0.002)
    assert expanded_levels(10**6) == pytest.approx([2.5, 97.5], abs=1e-3)


def test_bootstrap_is_seeded_and_named():
    _, m1 = _fit(LINEAR, 3)
    _, m2 = _fit(LINEAR, 3)
    assert m1.to_dict() == m2.to_dict()
    smp = overdispersed_residuals(LINEAR, CENTRES, np.random.default_rng(3))
    m3 = fit_range_model(smp.group_sigmas(), images=smp.image_sums(), rng=np.random.default_rng(4), n_resamples=499)
    assert m3.ci95 != m1.ci95                       # another seed, other resamples
    d = m1.to_dict()
    assert d["ci95_method"].startswith("image bootstrap, 499 resamples within sessions")
    assert d["fit"]["criterion"].startswith("QAIC") and d["fit"]["c_hat"] > 1.5   # spread is there
    assert all(g["sigma_ci95_px"][0] < g["sigma_px"] < g["sigma_ci95_px"][1] for g in d["groups"])
    assert sum(d["bootstrap"]["selection_frequency"].values()) == pytest.approx(1.0)
    assert d["per_axis"]["u"]["ci95_method"] == d["ci95_method"]


def test_constant_truth_with_image_spread_is_not_fitted_as_a_curve():
    # Oracle: known truth, sigma = 0.3 px at every range, per-image spread 20%. The issue: plain
    # AIC prefers a non-constant form in most seeds. QAIC + parsimony should choose constant in
    # >= 90% of 20 seeds (a non-constant pick needs chi2 / c-hat to drop by > 2 per extra
    # parameter: ~5-7% per seed, so >= 18 of 20 fails with probability ~ 0.1-0.15 on a fresh
    # seed set; these seeds are fixed).
    chosen, aic = [], []
    for seed in range(20):
        _, m = _fit(CONST, seed)
        chosen.append(m.form)
        aic.append(m.fit["aic_preferred_form"])
    assert chosen.count("constant") >= 18, chosen
    assert aic.count("constant") <= 10, aic        # the bug is real on this data


def test_linear_truth_with_image_spread_is_still_found():
    # Oracle: known truth sigma = 0.15 + 0.2 r px (a clear slope). A non-constant form in
    # >= 18 of 20 seeds, and linear in >= 14 (inverse mimics it over 0.6-1.5 m; within 2 QAIC the
    # paper's linear form is kept).
    chosen = [_fit(LINEAR, seed)[1].form for seed in range(20)]
    assert sum(f != "constant" for f in chosen) >= 18, chosen
    assert chosen.count("linear") >= 14, chosen


def test_coverage_of_group_sigma_and_parameters():
    # Oracle: known truth (true group sigma = sqrt(E sigma(r)^2) over the band; a = 0.2, b = 0.15).
    # 30 seeds x 4 groups = 120 group intervals, expected rate ~0.935 (bench/bench_coverage.py,
    # 100 seeds); binomial sd 2.3% -> window [0.85, 0.99]. Parameters: 30 intervals each, window
    # [0.83, 1]; that they are not too wide: the mean bootstrap sd is within 30% of the sd of the
    # estimates across seeds (Monte Carlo, ~13% relative noise at 30 seeds).
    hit_g = n_g = 0
    hits, est, sds = np.zeros(2), [], []
    for seed in range(30):
        smp, m = _fit(LINEAR, seed, form="linear")
        for g, truth in zip(m.groups, smp.true_group_sigma_px):
            hit_g += g["sigma_ci95_px"][0] <= truth <= g["sigma_ci95_px"][1]
            n_g += 1
        hits += [m.ci95["a"][0] <= 0.2 <= m.ci95["a"][1], m.ci95["b"][0] <= 0.15 <= m.ci95["b"][1]]
        est.append([m.a_px_per_m, m.b_px])
        sds.append([m.a_stderr, m.b_stderr])
    assert 0.85 <= hit_g / n_g <= 0.99, hit_g / n_g
    assert np.all(hits / 30 >= 0.83), hits
    ratio = np.mean(sds, axis=0) / np.std(est, axis=0, ddof=1)
    assert np.all((ratio > 0.7) & (ratio < 1.3)), ratio


def test_bad_image_sums_and_fallbacks():
    smp = overdispersed_residuals(LINEAR, CENTRES, np.random.default_rng(2))
    groups, sums = smp.group_sigmas(), smp.image_sums()
    with pytest.raises(ValueError, match="same groups"):
        fit_range_model(groups[::-1], images=sums)
    with pytest.raises(ValueError, match="resamples"):
        fit_range_model(groups, images=sums, n_resamples=10)
    # one image per group: nothing to resample; the fit says so and keeps the stated errors
    one = overdispersed_residuals(LINEAR, CENTRES, np.random.default_rng(2), images_per_group=1)
    m = fit_range_model(one.group_sigmas(), images=one.image_sums())
    assert m.bootstrap is None and m.ci95_method.startswith("normal") and any("one image" in n for n in m.notes)
    # without images: c-hat from the most general form, criterion still QAIC
    m = fit_range_model(groups, form="auto")
    assert "quadratic" in m.fit["c_hat_source"] and m.fit["criterion"].startswith("QAIC")
    assert GroupSigma.from_dict(groups[0].to_dict()) == groups[0]


def test_bootstrap_t_interval_takes_the_upper_t_quantile_for_its_lower_end():
    # Oracle: the bootstrap-t's definition (Efron & Tibshirani 1993, eq. 12.20), on the log scale:
    # [s exp(-t_97.5 se), s exp(-t_2.5 se)]. Hand-made resamples: 150 of 200 are the sample itself
    # (t = 0), 50 weight the one noisy image up (t > 0), so t_2.5 = 0 and t_97.5 > 0: the interval
    # reaches below the estimate and ends exactly at it. Swapped quantiles end above it instead.
    from camsensor.core.image_bootstrap import studentized_group_ci95

    m = 12
    var = np.r_[np.full(m - 1, 0.09), 0.36]                  # image 11 is noisier
    sums = ImageSums([f"i{k}" for k in range(m)], ["s"] * m, ["g"], n=np.full((m, 1), 50.0),
                     s_u=np.zeros((m, 1)), s_v=np.zeros((m, 1)), ss_u=50 * var[:, None], ss_v=50 * var[:, None],
                     s_r=np.full((m, 1), 50.0))
    weights = np.ones((200, m))
    weights[150:, -1], weights[150:, 0], weights[150:, 1] = 3.0, 0.0, 0.0   # same image count, one image x3
    lo, hi = studentized_group_ci95(sums, weights)[:, 0]
    estimate = group_sigma_px(sums, np.ones(m))[0]
    assert hi == pytest.approx(estimate, rel=1e-12) and lo < 0.97 * estimate


def test_c_hat_is_one_without_overdispersion_even_with_three_images():
    # Oracle: known truth, no image-to-image spread: c-hat's raw value is 1 in expectation. The
    # bootstrap variance over m images is (m - 1) / m of the sampling variance, which c-hat undoes
    # (m = 3: without it the mean would be 0.67). 60 seeds x 4 groups: the mean's sd is ~0.065
    # (each group's bootstrap variance from 3 images has ~2 dof), so [0.82, 1.2] is ~2.8 sd.
    raw = []
    for seed in range(60):
        smp = overdispersed_residuals(CONST, CENTRES, np.random.default_rng(seed), images_per_group=3, spread=0.0)
        m = fit_range_model(smp.group_sigmas(), form="constant", images=smp.image_sums(), per_axis=False,
                            rng=np.random.default_rng(500 + seed), n_resamples=199)
        raw.append(m.fit["c_hat_raw"])
    assert 0.82 < np.mean(raw) < 1.2, np.mean(raw)
