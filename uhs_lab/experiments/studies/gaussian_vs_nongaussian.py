"""§5.1.1: every filter under Gaussian vs exponential/Gaussian mixture noise, told the
nominal Gaussian or the true noise."""

from __future__ import annotations

from uhs_lab.experiments.claims import Claim, Experiment
from uhs_lab.experiments.labels import Config
from uhs_lab.experiments.rule2 import claim, not_comparable
from uhs_lab.experiments.spec import RunSpec
from uhs_lab.experiments.studies.options import (
    ALL_FILTERS,
    MERWE,
    MIXTURE,
    MIXTURE_R,
    ONE_SIDED,
    ONE_SIDED_R,
    notes,
    particles,
    specs_of,
    steps,
    thesis_filter,
    variant,
    with_smoother,
)
from uhs_lab.experiments.verdicts import Judgement, Rows, compare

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


ONE_SIDED_NOMINAL = CONFIGS["one_sided", "nominal"]
ONE_SIDED_TRUE = CONFIGS["one_sided", "true"]


def judge_ekf(rows: Rows) -> Judgement:
    """Second edition: "fragile" is EKF-SLAM's RMSE under the zero-mean mixture, told the
    nominal Gaussian, above its RMSE in the Gaussian world (paired); the thesis' "offset
    about 10 m" is under a road and noise it does not state — not comparable, reported
    beside with the one-sided (biased) mixture's result."""
    return claim([("EKF-SLAM above its Gaussian-world RMSE",
                   compare(rows, GAUSSIAN["ekf"], NOMINAL["ekf"]))],
                 beside=[("the thesis' ≈10 m", not_comparable(
                     rows, NOMINAL["ekf"], GAUSSIAN["ekf"], 10.0,
                     why="the thesis' road and noise magnitudes are not stated")),
                     ("one-sided mixture", compare(rows, GAUSSIAN["ekf"],
                                                   ONE_SIDED_NOMINAL["ekf"]))])


def judge_uhs_beats_gaussian_filters(world: dict[str, Config], one_sided: dict[str, Config]):
    """UHS (Stirling) below EKF-SLAM and UKF-SLAM (Stirling), paired: the decisive parts;
    the Merwe rule's UHS and UKF and the one-sided mixture's world beside."""
    def judge(rows: Rows) -> Judgement:
        uhs = world["uhs"]
        return claim(
            [(f"vs {other}", compare(rows, uhs, world[other])) for other in ("ekf", "ukf")],
            beside=[("Merwe rule: UHS vs UKF-SLAM", compare(
                        rows, variant(uhs, MERWE), variant(world["ukf"], MERWE))),
                    *((f"one-sided mixture: vs {other}",
                       compare(rows, one_sided["uhs"], one_sided[other]))
                      for other in ("ekf", "ukf"))])

    return judge


EXPERIMENT = Experiment(
    NAME, "5.1.1", "every filter under Gaussian vs exponential/Gaussian mixture noise, told "
    "the nominal Gaussian or the true noise", specs, notes=notes(NAME), runs=30,
    reference_columns=("noise", "model"), claims=(
        Claim("EKF-SLAM is fragile under non-Gaussian (exponential + Gaussian) noise when it "
              "assumes Gaussian noise", judge_ekf, needs=(GAUSSIAN["ekf"], NOMINAL["ekf"])),
        Claim("UHS copes with the non-Gaussian noise better than EKF/UKF-SLAM, every filter "
              "told the true noise", judge_uhs_beats_gaussian_filters(TRUE, ONE_SIDED_TRUE),
              needs=tuple(TRUE[f] for f in ("uhs", "ekf", "ukf"))),
        Claim("UHS copes with the non-Gaussian noise better than EKF/UKF-SLAM, every filter "
              "told the nominal Gaussian",
              judge_uhs_beats_gaussian_filters(NOMINAL, ONE_SIDED_NOMINAL),
              needs=tuple(NOMINAL[f] for f in ("uhs", "ekf", "ukf")))))
