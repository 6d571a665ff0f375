"""Theory curves for the isotropic point source and the pencil beam in an infinite medium.

Units: sigma_t = 1 (lengths in mfp), unit source power, fluence in mfp^-2.
See docs/theory.md for the formulas, their derivations and the accuracy of
the exact solution, docs/single-scattering.md for the once-scattered light.
"""

from scatterlib.theory._params import TheoryParameterError
from scatterlib.theory.bins import (
    cell_average,
    fluence_pencil_diffusion_bins,
    irradiance_pencil_diffusion_bins,
    pencil_uncollided_bin_average,
    shell_average,
)
from scatterlib.theory.cutoff import cutoff_fluence_bias
from scatterlib.theory.diffusion import (
    diffusion_coefficient_classical,
    diffusion_coefficient_deon,
    diffusion_coefficient_moment,
    diffusion_kernel,
    diffusion_kernel_flux,
    fluence_diffusion,
)
from scatterlib.theory.exact import (
    G_MAX,
    R_MIN,
    ExactSolutionError,
    case_discrete_eigenvalue,
    fluence_exact,
    fluence_exact_case,
    fluence_exact_fourier,
    fluence_uncollided,
    phi_hat_hg,
)
from scatterlib.theory.grosjean import GROSJEAN_VARIANTS, fluence_grosjean, grosjean_diffusion_coefficient
from scatterlib.theory.single import (
    azimuth_delta_shares,
    fluence_single_pencil,
    fluence_single_pencil_bins,
    fluence_single_pencil_theta_bins,
    fluence_single_point,
    fluence_single_point_bins,
    irradiance_single_pencil,
    irradiance_single_pencil_bins,
    irradiance_single_point,
    irradiance_single_point_bins,
    mean_scatterings,
    radiance_single_pencil,
    radiance_single_pencil_bins,
    scattering_order_probability,
)
from scatterlib.theory.pencil import (
    fluence_pencil_diffusion,
    irradiance_pencil_diffusion,
    pencil_source_depth,
    pencil_source_weight,
)

__all__ = [
    "G_MAX", "R_MIN", "GROSJEAN_VARIANTS", "ExactSolutionError", "TheoryParameterError",
    "fluence_uncollided", "fluence_diffusion", "fluence_grosjean", "fluence_exact",
    "fluence_exact_case", "fluence_exact_fourier", "phi_hat_hg", "case_discrete_eigenvalue",
    "diffusion_coefficient_classical", "diffusion_coefficient_moment", "diffusion_coefficient_deon",
    "grosjean_diffusion_coefficient", "diffusion_kernel", "diffusion_kernel_flux",
    "pencil_source_depth", "pencil_source_weight", "fluence_pencil_diffusion",
    "irradiance_pencil_diffusion", "shell_average", "cell_average",
    "pencil_uncollided_bin_average", "fluence_pencil_diffusion_bins",
    "irradiance_pencil_diffusion_bins", "cutoff_fluence_bias",
    "fluence_single_pencil", "irradiance_single_pencil", "radiance_single_pencil",
    "fluence_single_pencil_bins", "irradiance_single_pencil_bins", "fluence_single_pencil_theta_bins",
    "radiance_single_pencil_bins", "azimuth_delta_shares", "fluence_single_point",
    "irradiance_single_point", "fluence_single_point_bins", "irradiance_single_point_bins",
    "scattering_order_probability", "mean_scatterings",
]
