/// @file dielectric.h
/// @brief Dielectric properties of tissues: the Gabriel 1996 4-Cole-Cole model, the tissue
/// table's properties at a frequency, and a 3-pole Debye fit for FDTD solvers (gprMax).
///
/// Model (Gabriel, Lau & Gabriel 1996, Phys. Med. Biol. 41:2271-2293, eq. 3):
///   eps*(w) = eps_inf + sum_{n=1..4} d_eps_n / (1 + (j w tau_n)^(1 - alpha_n))
///             + sigma_i / (j w eps0)
///   eps_r = Re eps*,  sigma = -Im(eps*) w eps0  (time dependence e^{+j w t}).
/// The parameters are valid from 10 Hz to 100 GHz (the paper's fitted range): frequencies
/// outside it are refused.
#pragma once

#include <array>
#include <complex>
#include <string>
#include <vector>

#include "libfemo/core/tissue.h"

namespace femo {

/// Vacuum permittivity, F/m (CODATA 2018).
inline constexpr double kEpsilon0 = 8.8541878128e-12;
/// Validity range of the Gabriel 1996 parametric model, Hz.
inline constexpr double kGabrielMinHz = 10.0;
inline constexpr double kGabrielMaxHz = 100.0e9;

/// One row of the Gabriel 1996 table (times in seconds).
struct ColeCole {
    std::string tissue;                ///< row name, e.g. "Muscle"
    double epsInf = 1.0;               ///< permittivity at infinite frequency
    std::array<double, 4> deltaEps{};  ///< dispersion magnitudes
    std::array<double, 4> tau{};       ///< relaxation times, s
    std::array<double, 4> alpha{};     ///< broadening parameters (0 = Debye)
    double sigmaIonic = 0.0;           ///< static ionic conductivity, S/m

    /// @brief Complex relative permittivity eps*(f).
    /// @throw femo::InvalidInput if @a frequencyHz is outside 10 Hz - 100 GHz
    std::complex<double> permittivity(double frequencyHz) const;
};

/// Relative permittivity and conductivity at one frequency.
struct Dielectric {
    double epsR = 1.0;   ///< real relative permittivity
    double sigma = 0.0;  ///< effective conductivity, S/m
};

/// @brief eps_r and sigma from a complex relative permittivity at @a frequencyHz.
Dielectric dielectricFromPermittivity(std::complex<double> eps, double frequencyHz);

/// @brief Throw femo::InvalidInput unless @a frequencyHz is within 10 Hz - 100 GHz.
/// @param parameter what the frequency is (e.g. "frequencyHz"), the error's Subject::parameter; may
/// be empty
void checkFrequency(double frequencyHz, const std::string& parameter = "");

/// The Gabriel 1996 parameter table.
class ColeColeTable {
  public:
    /// @brief Read a tab-separated table (header row: tissue, eps_inf, d_eps1, tau1_ps,
    /// alpha1, d_eps2, tau2_ns, alpha2, sigma_ionic, d_eps3, tau3_us, alpha3, d_eps4, tau4_ms,
    /// alpha4; the unit suffix of each tau column is honoured).
    /// @throw femo::IoError if missing or malformed
    static ColeColeTable load(const std::string& path);
    /// @brief The table shipped with femo (TissueTable::dataFile("gabriel1996-colecole.tsv")).
    static const ColeColeTable& builtin();

    /// Null if the row is absent (names compare case-insensitively).
    const ColeCole* find(const std::string& tissue) const;
    const std::vector<ColeCole>& rows() const { return rows_; }

  private:
    std::vector<ColeCole> rows_;
};

/// What the exports and reports say about a tissue at a frequency.
struct TissueProperties {
    int id = 0;
    std::string name;
    double epsR = 1.0;
    double sigma = 0.0;  ///< S/m
    double densityKgM3 = 1000.0;
    std::string model;    ///< "gabriel1996:<row>" or "constant"
    std::string standIn;  ///< why the row stands in for this tissue (may be empty)
};

/// @brief Properties of @a tissue at @a frequencyHz: its Gabriel row, or its constants when
/// it has none.
/// @throw femo::InvalidInput if the frequency is out of range or the Gabriel row is unknown
TissueProperties tissueProperties(const Tissue& tissue, double frequencyHz,
                                  const ColeColeTable& table = ColeColeTable::builtin());

/// @brief The materials of a set of labels, one per id of @a ids, in that order.
///
/// With a frequency (> 0) each is tissueProperties() of its tissue. Without (0) each has only
/// the tissue's name, density and stand-in, its eps_r and sigma left at 1 and 0. An id absent
/// from @a table takes TissueProperties' defaults, the table's name for it ("label_<id>") and
/// the model "unknown"; with a frequency it is an error.
/// @throw femo::InvalidInput if a frequency is given and an id is absent from @a table, or
///        as tissueProperties()
std::vector<TissueProperties> materialsFor(const std::vector<int>& ids, double frequencyHz,
                                           const TissueTable& table);

/// Options of the Debye fit.
struct DebyeFitOptions {
    double minHz = 100.0e6;  ///< band start
    double maxHz = 6.0e9;    ///< band end
    int samples = 60;        ///< log-spaced fit frequencies over the band
    int iterations = 400;    ///< Nelder-Mead iterations over log10(tau)
};

/// A multi-pole Debye medium:
///   eps*(w) = epsInf + sum_k deltaEps_k / (1 + j w tau_k) + sigma / (j w eps0).
/// gprMax takes epsInf and sigma on the #material line and the poles on
/// #add_dispersion_debye.
struct DebyeFit {
    double epsInf = 1.0;
    std::array<double, 3> deltaEps{};
    std::array<double, 3> tau{};    ///< s, ascending
    double sigma = 0.0;             ///< static conductivity, S/m
    double maxEpsRelError = 0.0;    ///< max |eps_r fit / eps_r - 1| over the band samples
    double maxSigmaRelError = 0.0;  ///< max |sigma fit / sigma - 1| over the band samples
    /// Complex permittivity of the fit.
    std::complex<double> permittivity(double frequencyHz) const;
};

/// @brief Fit a 3-pole Debye medium (all terms non-negative, epsInf >= 1) to the Cole-Cole
/// curve over a band: for fixed relaxation times the amplitudes solve a non-negative linear
/// least-squares problem (Lawson & Hanson 1974, ch. 23) on residuals relative to |eps*|;
/// the relaxation times are optimised in log10 by Nelder-Mead.
/// @throw femo::InvalidInput for a band outside 10 Hz - 100 GHz or empty
/// @throw femo::SolverError if a least-squares solve fails
DebyeFit fitDebye(const ColeCole& model, const DebyeFitOptions& options = {});

}  // namespace femo
