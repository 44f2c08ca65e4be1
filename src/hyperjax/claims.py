"""The paper's claims, tested on finished runs (`hyperjax report` writes them to `claims.md`).

Each claim compares two methods' per-seed metric in one environment (Table 1: the evaluation return;
Table 2: meta-test success) with Welch's t-test (`scipy.stats.ttest_ind(equal_var=False)`, one-sided, seeds that
diverged left out), at p = 0.05:

* `a > b` ("beats"): held when the test of a > b rejects a <= b;
* `a >= b` ("matches or beats"): held unless the test of a < b rejects a >= b.

The claims (SPEC section 5; Beck et al. 2022, sections 5-6), in every environment that has both methods:

* Table 1: (1) naive initialisation makes hypernetworks fail, read as Bias-HyperInit beating naive Kaiming and
  naive Normc; (2) Bias-HyperInit matches or beats HFI; (3) a hypernetwork with Bias-HyperInit matches or beats
  the standard architecture.
* Table 2 (Meta-World meta-test success: ML1 Pick-Place, ML10): (1) Bias-HyperInit beats the standard policy;
  (2) Bias-HyperInit matches or beats HFI; (3) FiLM with Bias-HyperInit beats FiLM with naive Normc; (4) a
  hypernetwork with HFI beats the standard policy (ML10's VariBAD rows: both hypernetworks at about twice the
  standard policy's success); (5) under RL2, Bias-HyperInit beats the standard policy (ML10: about twice).
* The base-size study (table 3 here: the size study's runs, one comparison per environment and base size):
  a hypernetwork with Bias-HyperInit matches or beats the standard architecture at equal base size; and (table 4
  here) at equal total parameters once large enough, read as the XL hypernetwork matching or beating the XXL
  standard policy, whose parameter count the paper chose to equal the XL hypernetwork's.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
from scipy import stats

from hyperjax.metrics_log import mean_se

P_VALUE = 0.05


@dataclass(frozen=True)
class Claim:
    number: str  # the paper's numbering, e.g. "1", "2"
    a: str  # method names as in report.METHOD_NAMES
    relation: str  # ">" (beats) or ">=" (matches or beats)
    b: str
    table: int  # 1: evaluation return, 2: meta-test success, 3 / 4: the size study's evaluation return at equal
    # base size / at equal total parameters


CLAIMS = (
    Claim("1", "bias", ">", "kaiming", 1),
    Claim("1", "bias", ">", "normc", 1),
    Claim("2", "bias", ">=", "hfi", 1),
    Claim("3", "bias", ">=", "standard", 1),
    Claim("1", "bias", ">", "standard", 2),
    Claim("2", "bias", ">=", "hfi", 2),
    Claim("3", "film_bias", ">", "film_normc", 2),
    Claim("4", "hfi", ">", "standard", 2),
    Claim("5", "rl2_bias", ">", "rl2_standard", 2),
    Claim("1", "bias", ">=", "standard", 3),
    Claim("2", "bias", ">=", "standard", 4),
)


@dataclass(frozen=True)
class Verdict:
    claim: Claim
    env: str
    a: tuple[float, float, int]  # mean, s.e., seeds (not diverged)
    b: tuple[float, float, int]
    p: float  # of the one-sided test that decides (NaN with fewer than 2 seeds on a side)
    held: bool | None  # None: too few seeds to test


def judge(claim: Claim, env: str, a: np.ndarray, b: np.ndarray) -> Verdict:
    """The verdict on `claim` in `env` from the per-seed metrics `a` and `b` (NaN: a diverged seed)."""
    a, b = np.asarray(a, float), np.asarray(b, float)
    a, b = a[np.isfinite(a)], b[np.isfinite(b)]
    summary = lambda x: (*mean_se(x), len(x))  # noqa: E731
    if len(a) < 2 or len(b) < 2:
        return Verdict(claim, env, summary(a), summary(b), float("nan"), None)
    if claim.relation == ">":
        p = float(stats.ttest_ind(a, b, equal_var=False, alternative="greater").pvalue)
        held = p < P_VALUE
    else:
        p = float(stats.ttest_ind(a, b, equal_var=False, alternative="less").pvalue)
        held = p >= P_VALUE
    return Verdict(claim, env, summary(a), summary(b), p, held)


def verdicts(samples: dict[int, dict[tuple[str, str], np.ndarray]]) -> list[Verdict]:
    """Every claim in every environment whose table has both of its methods; `samples[table][(method, env)]` is
    the per-seed metric."""
    out = []
    for claim in CLAIMS:
        cells = samples.get(claim.table, {})
        envs = sorted({env for _, env in cells})
        out += [judge(claim, env, cells[(claim.a, env)], cells[(claim.b, env)]) for env in envs
                if (claim.a, env) in cells and (claim.b, env) in cells]
    return out


def markdown(results: list[Verdict], method_names: dict[str, str], env_names: dict[str, str]) -> str:
    """The verdicts as a markdown table, with how they were decided."""
    words = {">": "beats", ">=": "matches or beats"}
    lines = ["| table | claim | environment | a: mean ± s.e. (seeds) | b: mean ± s.e. (seeds) | p | held |",
             "|---|---|---|---|---|---|---|"]
    for v in results:
        c = v.claim
        held = "too few seeds" if v.held is None else ("yes" if v.held else "**no**")
        lines.append(f"| {c.table} | ({c.number}) {method_names.get(c.a, c.a)} {words[c.relation]} "
                     f"{method_names.get(c.b, c.b)} | {env_names.get(v.env, v.env)} | "
                     f"{v.a[0]:.4g} ± {v.a[1]:.2g} ({v.a[2]}) | {v.b[0]:.4g} ± {v.b[1]:.2g} ({v.b[2]}) | "
                     f"{v.p:.3g} | {held} |")
    return "\n".join(lines) + (
        "\n\nWelch's t-test, one-sided, over the seeds that did not diverge (table 1: evaluation return; table 2: "
        "meta-test success; table 3: the size study, evaluation return at each base size; table 4: the size study "
        "at equal total parameters, HN Bias-HyperInit at base XL against Standard at XXL). 'beats': held when "
        "the test of a > b gives p < 0.05. 'matches or beats': held unless the test of a < b gives p < 0.05 (p "
        "is that test's). Claim (1) of table 1, naive initialisation "
        "makes hypernetworks fail, is read as Bias-HyperInit beating naive Kaiming and naive Normc.\n")
