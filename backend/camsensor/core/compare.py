"""Compare two analyses: how far apart are their group sigmas and sigma(range) parameters?

Two analyses often share photos (the same photos re-analysed with another camera model,
another outlier threshold, an image excluded). Their estimates are then correlated and
the usual sqrt(sd_a^2 + sd_b^2) overstates the noise of the difference. Here both are
resampled together with the analysis' own image bootstrap (image_bootstrap.resample_counts:
each session's photos drawn with replacement, as many as it has): a photo both analyses used
(the same content, whatever its name in each) gets the same count in both (paired), the others
their own. Each resample recomputes every matched group's sigma and refits sigma(range) of both
analyses (from the per-image sums each result keeps under "image_sums"); delta = B - A, its sd
and 95% percentile interval over resamples, and delta / sd.
"""

from __future__ import annotations

from typing import Any

import numpy as np

from .image_bootstrap import (DEFAULT_N_RESAMPLES, DEFAULT_SEED, ImageSums, group_moments, group_sigma_px,
                              resample_counts)
from .range_model import _FORMS, wls_batch

__all__ = ["compare_analyses"]

METHOD = ("paired image bootstrap: each session's photos resampled with replacement, a photo both analyses "
          "used (paired by {pairing}) drawn alike in both, {n} resamples; interval: percentile")


def _sums(result: dict[str, Any], which: str) -> ImageSums:
    if not result.get("image_sums"):
        raise ValueError(f"analysis {which} has no per-image sums (it predates them); re-run it to compare")
    return ImageSums.from_dict(result["image_sums"])


def _fit_keys(result: dict[str, Any]) -> list[str]:
    src = result.get("fit_source")
    return [f"{g['source']}:{g['label']}" for g in result.get("groups", []) if g["source"] == src]


def _range_fit(sums: ImageSums, weights: np.ndarray, keys: list[str], form: str) -> np.ndarray:
    """(B, k) parameters of `form` fitted to the pooled group sigmas of keys under weights (B, M),
    weighted by the Gaussian stated errors sigma / sqrt(4 (n - 1)) as the analysis fits them."""
    sub = sums.select(keys)
    m = group_moments(sub, weights)
    s = np.sqrt(0.5 * (m["var_u"] + m["var_v"]))
    with np.errstate(invalid="ignore", divide="ignore"):
        se = s / np.sqrt(4.0 * (m["n"] - 1.0))
    return wls_batch(form, m["range_m"], s, se)[0]


def _summary(a: np.ndarray, b: np.ndarray, a_b: np.ndarray, b_b: np.ndarray) -> dict[str, Any]:
    d = b_b - a_b
    d = d[np.isfinite(d)]
    sd = float(np.std(d, ddof=1)) if d.size > 1 else None
    delta = float(b - a)
    return {"a": float(a), "b": float(b), "delta": delta, "sd_delta": sd,
            "z": delta / sd if sd else None,
            "ci95_delta": [float(np.percentile(d, 2.5)), float(np.percentile(d, 97.5))] if d.size > 1 else None}


def _pairing_keys(sums: ImageSums, photo: dict[str, Any] | None, which: str) -> list[str]:
    """The key each image of an analysis is paired by: its photo's content hash when `photo` (image name
    -> sha256) knows it, else a key of its own (never paired). A hash seen twice counts once."""
    keys, seen = [], set()
    for name in sums.image:
        key = f"sha256:{photo[name]}" if photo and photo.get(name) else f"{which}:{name}"
        if key in seen:
            key = f"{which}:{name}"
        seen.add(key)
        keys.append(key)
    return keys


def compare_analyses(result_a: dict[str, Any], result_b: dict[str, Any], n_resamples: int = DEFAULT_N_RESAMPLES,
                     rng: np.random.Generator | None = None, photo_a: dict[str, Any] | None = None,
                     photo_b: dict[str, Any] | None = None) -> dict[str, Any]:
    """JSON-safe comparison of two analysis results (run_analysis documents). See the module doc.

    photo_a, photo_b: image name -> the photo's sha256, for each analysis; photos are paired by it
    (the same photo renamed is shared, two photos of the same name are not). Without them photos
    are paired by name.

    Returns {"shared_images" (A's names), "n_shared", "n_only_a", "n_only_b", "method", "pairing",
    "groups": [{"key", "label", "source", "sigma_px": {a, b, delta, sd_delta, z, ci95_delta}}],
    "range_model": {"linear": {"a_px_per_m": {...}, "b_px": {...}}, <common form>: {...}}}.
    Groups are matched by source and label; the range models compare their linear fits
    (always reported) and, when both chose it, their common form.
    """
    A, B = _sums(result_a, "A"), _sums(result_b, "B")
    if int(n_resamples) < 99:
        raise ValueError("a bootstrap comparison needs at least 99 resamples")
    rng = rng if rng is not None else np.random.default_rng(DEFAULT_SEED)
    by_content = photo_a is not None and photo_b is not None
    keysA = _pairing_keys(A, photo_a, "a") if by_content else [f"name:{x}" for x in A.image]
    keysB = _pairing_keys(B, photo_b, "b") if by_content else [f"name:{x}" for x in B.image]
    union = list(dict.fromkeys(keysA + keysB))
    col = {key: j for j, key in enumerate(union)}
    # strata: a photo's session in A and in B (shared photos, and each analysis' own, apart)
    stratum_of = {key: ["", ""] for key in union}
    for side, keys, sums in ((0, keysA, A), (1, keysB, B)):
        for key, stratum in zip(keys, sums.stratum):
            stratum_of[key][side] = stratum
    counts = resample_counts(["\x1f".join(stratum_of[key]) for key in union], int(n_resamples), rng)
    wA, wB = counts[:, [col[k] for k in keysA]], counts[:, [col[k] for k in keysB]]
    oneA, oneB = np.ones(len(A.image)), np.ones(len(B.image))
    shared_keys = set(keysA) & set(keysB)
    shared = sorted(name for name, key in zip(A.image, keysA) if key in shared_keys)

    groups = []
    sA, sB = group_sigma_px(A, oneA), group_sigma_px(B, oneB)      # (G,), once for every group
    bA, bB = group_sigma_px(A, wA), group_sigma_px(B, wB)          # (B, G)
    for key in [k for k in A.groups if k in B.groups]:
        ja, jb = A.groups.index(key), B.groups.index(key)
        source, _, label = key.partition(":")
        groups.append({"key": key, "label": label, "source": source,
                       "sigma_px": _summary(sA[ja], sB[jb], bA[:, ja], bB[:, jb])})

    fitA, fitB = _fit_keys(result_a), _fit_keys(result_b)
    forms = ["linear"]
    fa = (result_a.get("sensor_model") or {}).get("range_model", {}).get("form")
    fb = (result_b.get("sensor_model") or {}).get("range_model", {}).get("form")
    if fa == fb and fa not in (None, "linear"):
        forms.append(fa)
    range_model = {}
    for form in forms:
        k = len(_FORMS[form][0])
        if len(fitA) < max(k, 2) or len(fitB) < max(k, 2):
            continue
        pa, pb = _range_fit(A, oneA[None], fitA, form)[0], _range_fit(B, oneB[None], fitB, form)[0]
        ba, bb = _range_fit(A, wA, fitA, form), _range_fit(B, wB, fitB, form)
        range_model[form] = {name: _summary(pa[j], pb[j], ba[:, j], bb[:, j])
                             for j, name in enumerate(_FORMS[form][0])}
    pairing = "photo content (sha256)" if by_content else "image name"
    return {"shared_images": shared, "n_shared": len(shared), "n_only_a": len(A.image) - len(shared),
            "n_only_b": len(B.image) - len(shared), "pairing": pairing,
            "method": METHOD.format(n=int(n_resamples), pairing=pairing), "groups": groups, "range_model": range_model}
