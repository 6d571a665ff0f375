"""Per-bin status bits stored in ``<model>_<variant>_status`` (0 = clean fit)."""

NO_SIGNAL = 1  # too few bins with counts or too low S/N: not fitted (parameters NaN)
LSQ_FAILED = 2  # least_squares raised, did not converge, or produced non-finite values
AT_BOUND = 4  # a parameter ended at a bound of its allowed range
UNRESOLVED = 8  # lobe (1/e width) narrower than half the sub-sample spacing: bin averages inaccurate
DEGENERATE = 16  # Jacobian (nearly) rank deficient: some error bars are huge
MCMC_NOT_CONVERGED = 32  # chain shorter than n_tau autocorrelation times at the step budget
MCMC_FAILED = 64  # MCMC raised or produced non-finite output
SEED_PARAMS_UNDEFINED = 128  # DE only: |gamma| tiny, seed (log a, beta) huge / meaningless
ONE_STEP_WEIGHTS = 256  # model-based re-weighting found no fixed point: one-step weights kept

NAMES = {
    NO_SIGNAL: "no_signal",
    LSQ_FAILED: "lsq_failed",
    AT_BOUND: "at_bound",
    UNRESOLVED: "unresolved",
    DEGENERATE: "degenerate",
    MCMC_NOT_CONVERGED: "mcmc_not_converged",
    MCMC_FAILED: "mcmc_failed",
    SEED_PARAMS_UNDEFINED: "seed_params_undefined",
    ONE_STEP_WEIGHTS: "one_step_weights",
}


def describe(status: int) -> str:
    """Comma-separated names of the bits set in ``status`` ("ok" for 0)."""
    names = [n for b, n in NAMES.items() if int(status) & b]
    return ",".join(names) if names else "ok"


def as_attr() -> str:
    return "; ".join(f"{b}={n}" for b, n in NAMES.items())
