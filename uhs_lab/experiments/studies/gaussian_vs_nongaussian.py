"""§5.1.1: every filter under Gaussian vs exponential/Gaussian mixture noise, told the
nominal Gaussian or the true noise."""

from __future__ import annotations

from uhs_lab.experiments.claims import Claim, Experiment
from uhs_lab.experiments.labels import Config
from uhs_lab.experiments.spec import RunSpec
from uhs_lab.experiments.studies.options import (
    ALL_FILTERS,
    MIXTURE,
    MIXTURE_R,
    ONE_SIDED,
    ONE_SIDED_R,
    notes,
    particles,
    specs_of,
    steps,
    thesis_filter,
    with_smoother,
)
from uhs_lab.experiments.verdicts import Judgement, Rows, compare, join, mean_of

NAME = "gaussian_vs_nongaussian"
#: the worlds: (noise, what the filters are told, its label setting). ``mixture`` is
#: zero-mean (the thesis'); ``one_sided`` the first edition's biased mixture, a named
#: robustness variant
WORLDS = (("gaussian", "nominal", ("gaussian",)), ("mixture", "nominal", ("mixture", "nominal")),
          ("mixture", "true", ("mixture", "true")),
          ("one_sided", "nominal", ("one_sided", "nominal")),
          ("one_sided", "true", ("one_sided", "true")))
NOISE = {"gaussian": {}, "mixture": {"motion_noise": MIXTURE, "sensor_noise": MIXTURE_R},
         "one_sided": {"motion_noise": ONE_SIDED, "sensor_noise": ONE_SIDED_R}}
CONFIGS = {(noise, model): {f: Config(f, setting=setting) for f in (*ALL_FILTERS, "isam2")}
           for noise, model, setting in WORLDS}
GAUSSIAN = CONFIGS["gaussian", "nominal"]
NOMINAL = CONFIGS["mixture", "nominal"]
TRUE = CONFIGS["mixture", "true"]


def specs(runs: int, scale: str) -> list[RunSpec]:
    """Every filter in a Gaussian world, and in each mixture world (zero-mean, and the
    one-sided variant) twice: told the nominal Gaussian (the thesis' mis-specified EKF)
    and told the true noise models (``matched="true"``: true moments for the Gaussian
    filters, true densities for the particle filters) — the same information for every
    filter in each case. UKF-SLAM and UHS with Stirling's sigma points, and with the
    scaled Merwe rule as variant ``merwe``."""
    entries = []
    n = particles(scale, 100)
    for noise, model, _ in WORLDS:
        kw = dict(scenario="loop", max_steps=steps(scale, None, 600), matched=model,
                  tags={"noise": noise, "model": model}, **NOISE[noise])
        for f in ALL_FILTERS:
            entries += thesis_filter(CONFIGS[noise, model][f],
                                     dict(n_particles=None if f in ("ekf", "ukf") else n, **kw))
        with_smoother(entries, CONFIGS[noise, model]["isam2"], **kw)
    return specs_of(NAME, runs, entries)


def judge_ekf(rows: Rows) -> Judgement:
    j = compare(rows, GAUSSIAN["ekf"], NOMINAL["ekf"])
    e, g = mean_of(rows, NOMINAL["ekf"]), mean_of(rows, GAUSSIAN["ekf"])
    return Judgement(f"EKF RMSE {g:.3f} m (Gaussian) vs {e:.3f} m (mixture, nominal model; "
                     f"thesis: an offset of about 10 m); {j.measured}", j.verdict, j.detail)


def judge_uhs_beats_gaussian_filters(world: dict[str, Config]):
    def judge(rows: Rows) -> Judgement:
        return join([("", compare(rows, world["uhs"], world[other])) for other in ("ekf", "ukf")])

    return judge


EXPERIMENT = Experiment(
    NAME, "5.1.1", "every filter under Gaussian vs exponential/Gaussian mixture noise, told "
    "the nominal Gaussian or the true noise", specs, notes=notes(NAME), runs=30,
    reference_columns=("noise", "model"), claims=(
        Claim("EKF-SLAM is fragile under non-Gaussian (exponential + Gaussian) noise when it "
              "assumes Gaussian noise", judge_ekf, needs=(GAUSSIAN["ekf"], NOMINAL["ekf"])),
        Claim("UHS copes with the non-Gaussian noise better than EKF/UKF-SLAM, every filter "
              "told the true noise", judge_uhs_beats_gaussian_filters(TRUE),
              needs=tuple(TRUE[f] for f in ("uhs", "ekf", "ukf"))),
        Claim("UHS copes with the non-Gaussian noise better than EKF/UKF-SLAM, every filter "
              "told the nominal Gaussian", judge_uhs_beats_gaussian_filters(NOMINAL),
              needs=tuple(NOMINAL[f] for f in ("uhs", "ekf", "ukf")))))
