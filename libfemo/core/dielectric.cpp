// Gabriel 1996 4-Cole-Cole dielectric model, tissue properties at a frequency (one tissue or
// the materials of a set of labels), and a 3-pole Debye fit (see dielectric.h for the formulas and
// their sources).
#include "libfemo/core/dielectric.h"

#include <Eigen/Dense>
#include <algorithm>
#include <cctype>
#include <cmath>
#include <fstream>
#include <limits>
#include <numbers>
#include <sstream>

#include "libfemo/core/error.h"
#include "text.h"

namespace femo {

namespace {

std::vector<std::string> splitTabs(const std::string& line) {
    std::vector<std::string> out;
    std::string cell;
    std::istringstream in(line);
    while (std::getline(in, cell, '\t')) out.push_back(trim(cell));
    return out;
}

/// Seconds per unit of a tau column's suffix ("tau1_ps" -> 1e-12).
double tauUnit(const std::string& column, const std::string& path) {
    const auto u = column.substr(column.rfind('_') + 1);
    if (u == "s") return 1.0;
    if (u == "ms") return 1e-3;
    if (u == "us") return 1e-6;
    if (u == "ns") return 1e-9;
    if (u == "ps") return 1e-12;
    throw IoError(Subject::file(path), "unknown time unit in column '" + column + "'");
}

}  // namespace

void checkFrequency(double frequencyHz, const std::string& parameter) {
    if (!std::isfinite(frequencyHz) || frequencyHz < kGabrielMinHz || frequencyHz > kGabrielMaxHz) {
        std::ostringstream s;
        s << "frequency " << frequencyHz
          << " Hz is outside the validity range of the Gabriel 1996 model (10 Hz - 100 GHz)";
        throw InvalidInput(Subject::parameter(parameter), s.str());
    }
}

std::complex<double> ColeCole::permittivity(double frequencyHz) const {
    checkFrequency(frequencyHz);
    const double w = 2.0 * std::numbers::pi * frequencyHz;
    std::complex<double> eps(epsInf, 0.0);
    for (int n = 0; n < 4; ++n) {
        if (deltaEps[n] == 0.0) continue;
        // (j w tau)^(1 - alpha) on the principal branch: (w tau)^(1-a) e^{j pi (1-a) / 2}.
        const double m = std::pow(w * tau[n], 1.0 - alpha[n]);
        const double phase = 0.5 * std::numbers::pi * (1.0 - alpha[n]);
        const std::complex<double> jwt = std::polar(m, phase);
        eps += deltaEps[n] / (1.0 + jwt);
    }
    eps += sigmaIonic / std::complex<double>(0.0, w * kEpsilon0);
    return eps;
}

Dielectric dielectricFromPermittivity(std::complex<double> eps, double frequencyHz) {
    const double w = 2.0 * std::numbers::pi * frequencyHz;
    return {eps.real(), -eps.imag() * w * kEpsilon0};
}

ColeColeTable ColeColeTable::load(const std::string& path) {
    std::ifstream in(path);
    if (!in) throw IoError(Subject::file(path), "no such file");
    std::string line;
    if (!std::getline(in, line)) throw IoError(Subject::file(path), "empty Cole-Cole table");
    const auto header = splitTabs(line);
    // Column positions by name so a reordered table still reads correctly.
    auto column = [&](const std::string& name) -> std::size_t {
        for (std::size_t i = 0; i < header.size(); ++i) {
            if (header[i] == name || header[i].rfind(name + "_", 0) == 0) return i;
        }
        throw IoError(Subject::file(path), "missing column '" + name + "'");
    };
    const std::size_t cTissue = column("tissue"), cInf = column("eps_inf"),
                      cSigma = column("sigma_ionic");
    std::array<std::size_t, 4> cD{}, cT{}, cA{};
    std::array<double, 4> unit{};
    for (int n = 0; n < 4; ++n) {
        const auto k = std::to_string(n + 1);
        cD[n] = column("d_eps" + k);
        cT[n] = column("tau" + k);
        cA[n] = column("alpha" + k);
        unit[n] = tauUnit(header[cT[n]], path);
    }
    ColeColeTable table;
    int lineNo = 1;
    while (std::getline(in, line)) {
        ++lineNo;
        if (trim(line).empty() || line[0] == '#') continue;
        const auto cells = splitTabs(line);
        if (cells.size() < header.size()) {
            throw IoError(Subject::file(path),
                          "line " + std::to_string(lineNo) + ": " + std::to_string(cells.size()) +
                              " cells, expected " + std::to_string(header.size()));
        }
        auto num = [&](std::size_t c) {
            try {
                std::size_t used = 0;
                const double v = std::stod(cells[c], &used);
                if (used != cells[c].size() || !std::isfinite(v)) throw std::invalid_argument("");
                return v;
            } catch (const std::exception&) {
                throw IoError(Subject::file(path), "line " + std::to_string(lineNo) + ": '" +
                                                       cells[c] + "' is not a number (column " +
                                                       header[c] + ")");
            }
        };
        ColeCole row;
        row.tissue = cells[cTissue];
        row.epsInf = num(cInf);
        row.sigmaIonic = num(cSigma);
        for (int n = 0; n < 4; ++n) {
            row.deltaEps[n] = num(cD[n]);
            row.tau[n] = num(cT[n]) * unit[n];
            row.alpha[n] = num(cA[n]);
        }
        table.rows_.push_back(std::move(row));
    }
    if (table.rows_.empty()) throw IoError(Subject::file(path), "no rows in Cole-Cole table");
    return table;
}

const ColeColeTable& ColeColeTable::builtin() {
    static const ColeColeTable table = load(TissueTable::dataFile("gabriel1996-colecole.tsv"));
    return table;
}

const ColeCole* ColeColeTable::find(const std::string& tissue) const {
    const auto key = lower(tissue);
    for (const auto& r : rows_) {
        if (lower(r.tissue) == key) return &r;
    }
    return nullptr;
}

TissueProperties tissueProperties(const Tissue& tissue, double frequencyHz,
                                  const ColeColeTable& table) {
    checkFrequency(frequencyHz);
    TissueProperties p;
    p.id = tissue.id;
    p.name = tissue.name;
    p.densityKgM3 = tissue.densityKgM3;
    p.standIn = tissue.standIn;
    if (tissue.gabriel.empty()) {
        p.epsR = tissue.constantEpsR;
        p.sigma = tissue.constantSigma;
        p.model = "constant";
        return p;
    }
    const ColeCole* row = table.find(tissue.gabriel);
    if (!row) {
        throw InvalidInput(Subject::object(tissue.name), "Gabriel 1996 row '" + tissue.gabriel +
                                                             "' is not in the Cole-Cole table");
    }
    const auto d = dielectricFromPermittivity(row->permittivity(frequencyHz), frequencyHz);
    p.epsR = d.epsR;
    p.sigma = d.sigma;
    p.model = "gabriel1996:" + row->tissue;
    return p;
}

std::vector<TissueProperties> materialsFor(const std::vector<int>& ids, double frequencyHz,
                                           const TissueTable& table) {
    std::vector<TissueProperties> out;
    for (int id : ids) {
        const Tissue* t = table.byId(id);
        if (!t) {
            if (frequencyHz > 0.0) {
                throw InvalidInput(Subject::none(),
                                   "label " + std::to_string(id) +
                                       " is not in the tissue table: no dielectric properties");
            }
            TissueProperties p;
            p.id = id;
            p.name = table.nameOf(id);
            p.model = "unknown";
            out.push_back(p);
            continue;
        }
        if (frequencyHz > 0.0) {
            out.push_back(tissueProperties(*t, frequencyHz));
        } else {
            TissueProperties p;
            p.id = id;
            p.name = t->name;
            p.densityKgM3 = t->densityKgM3;
            p.standIn = t->standIn;
            out.push_back(p);
        }
    }
    return out;
}

// ---------------------------------------------------------------------------------------------
// Debye fit

std::complex<double> DebyeFit::permittivity(double frequencyHz) const {
    const double w = 2.0 * std::numbers::pi * frequencyHz;
    std::complex<double> eps(epsInf, 0.0);
    for (int k = 0; k < 3; ++k) eps += deltaEps[k] / std::complex<double>(1.0, w * tau[k]);
    eps += sigma / std::complex<double>(0.0, w * kEpsilon0);
    return eps;
}

namespace {

/// Least squares on the columns @a passive of A, checked: full column rank, finite result.
Eigen::VectorXd solvePassive(const Eigen::MatrixXd& A, const Eigen::VectorXd& b,
                             const std::vector<int>& passive) {
    Eigen::MatrixXd Ap(A.rows(), static_cast<Eigen::Index>(passive.size()));
    for (std::size_t i = 0; i < passive.size(); ++i) Ap.col(i) = A.col(passive[i]);
    Eigen::ColPivHouseholderQR<Eigen::MatrixXd> qr(Ap);
    if (qr.info() != Eigen::Success || qr.rank() < Ap.cols()) {
        throw SolverError(Subject::object("debye fit"),
                          "rank-deficient least-squares system (poles coincide)");
    }
    Eigen::VectorXd s = qr.solve(b);
    if (!s.allFinite())
        throw SolverError(Subject::object("debye fit"),
                          "least-squares solve gave non-finite values");
    return s;
}

/// Lawson-Hanson active-set non-negative least squares: min |A x - b|, x >= 0.
Eigen::VectorXd nnls(const Eigen::MatrixXd& A, const Eigen::VectorXd& b) {
    const int n = static_cast<int>(A.cols());
    Eigen::VectorXd x = Eigen::VectorXd::Zero(n);
    std::vector<bool> inP(n, false);
    const double tol = 1e-12 * std::max(1.0, A.norm() * b.norm());
    for (int outer = 0; outer < 3 * n + 10; ++outer) {
        const Eigen::VectorXd w = A.transpose() * (b - A * x);
        int t = -1;
        double best = tol;
        for (int j = 0; j < n; ++j) {
            if (!inP[j] && w[j] > best) {
                best = w[j];
                t = j;
            }
        }
        if (t < 0) break;
        inP[t] = true;
        for (int inner = 0; inner < 3 * n + 10; ++inner) {
            std::vector<int> P;
            for (int j = 0; j < n; ++j)
                if (inP[j]) P.push_back(j);
            const Eigen::VectorXd sP = solvePassive(A, b, P);
            Eigen::VectorXd s = Eigen::VectorXd::Zero(n);
            for (std::size_t i = 0; i < P.size(); ++i) s[P[i]] = sP[i];
            bool feasible = true;
            for (int j : P) feasible = feasible && s[j] > 0.0;
            if (feasible) {
                x = s;
                break;
            }
            double alpha = 1.0;
            for (int j : P) {
                if (s[j] <= 0.0) alpha = std::min(alpha, x[j] / (x[j] - s[j]));
            }
            x += alpha * (s - x);
            for (int j : P) {
                if (x[j] <= 1e-14) {
                    x[j] = 0.0;
                    inP[j] = false;
                }
            }
        }
    }
    return x;
}

struct FitProblem {
    std::vector<double> omega;
    std::vector<std::complex<double>> target;

    /// Amplitudes (epsInf - 1, d_eps 1..3, sigma) for fixed taus and the squared residual.
    double solve(const std::array<double, 3>& tau, Eigen::VectorXd* amplitudes) const {
        const int m = static_cast<int>(omega.size());
        Eigen::MatrixXd A(2 * m, 5);
        Eigen::VectorXd b(2 * m);
        for (int i = 0; i < m; ++i) {
            const double w = omega[i];
            const double scale = 1.0 / std::abs(target[i]);  // relative residuals
            const std::complex<double> t = target[i] - 1.0;  // epsInf = 1 + x0, x0 >= 0
            std::array<std::complex<double>, 5> col;
            col[0] = 1.0;
            for (int k = 0; k < 3; ++k) col[1 + k] = 1.0 / std::complex<double>(1.0, w * tau[k]);
            col[4] = 1.0 / std::complex<double>(0.0, w * kEpsilon0);
            for (int c = 0; c < 5; ++c) {
                A(2 * i, c) = col[c].real() * scale;
                A(2 * i + 1, c) = col[c].imag() * scale;
            }
            b[2 * i] = t.real() * scale;
            b[2 * i + 1] = t.imag() * scale;
        }
        // Unit-norm columns for conditioning (sigma's column is ~1/(w eps0) larger).
        Eigen::VectorXd norms = A.colwise().norm().transpose();
        for (int c = 0; c < 5; ++c) {
            if (!(norms[c] > 0.0) || !std::isfinite(norms[c])) {
                throw SolverError(Subject::object("debye fit"), "degenerate fit column");
            }
            A.col(c) /= norms[c];
        }
        Eigen::VectorXd x = nnls(A, b);
        const double r = (A * x - b).squaredNorm();
        if (amplitudes) *amplitudes = x.cwiseQuotient(norms);
        return r;
    }
};

}  // namespace

DebyeFit fitDebye(const ColeCole& model, const DebyeFitOptions& options) {
    checkFrequency(options.minHz);
    checkFrequency(options.maxHz);
    if (!(options.maxHz > options.minHz)) {
        throw InvalidInput(Subject::none(), "Debye fit band is empty (min >= max)");
    }
    if (options.samples < 8)
        throw InvalidInput(Subject::none(), "Debye fit needs at least 8 samples");

    FitProblem problem;
    const double l0 = std::log10(options.minHz), l1 = std::log10(options.maxHz);
    for (int i = 0; i < options.samples; ++i) {
        const double f = std::pow(10.0, l0 + (l1 - l0) * i / (options.samples - 1));
        problem.omega.push_back(2.0 * std::numbers::pi * f);
        problem.target.push_back(model.permittivity(f));
    }

    // Relaxation times are searched in log10 seconds, kept within two decades of the band.
    const double pLo = -std::log10(2.0 * std::numbers::pi * options.maxHz) - 2.0;
    const double pHi = -std::log10(2.0 * std::numbers::pi * options.minHz) + 2.0;
    auto objective = [&](const std::array<double, 3>& p) {
        std::array<double, 3> tau;
        double penalty = 0.0;
        for (int k = 0; k < 3; ++k) {
            const double q = std::clamp(p[k], pLo, pHi);
            penalty += (p[k] - q) * (p[k] - q);
            tau[k] = std::pow(10.0, q);
        }
        // Coincident poles make the system rank-deficient: keep them a little apart.
        for (int a = 0; a < 3; ++a)
            for (int b = a + 1; b < 3; ++b)
                if (std::abs(p[a] - p[b]) < 1e-3) return std::numeric_limits<double>::max();
        return problem.solve(tau, nullptr) + penalty;
    };

    // Nelder-Mead (Lagarias et al. 1998 coefficients) from poles spread over the band.
    using P = std::array<double, 3>;
    std::array<P, 4> simplex;
    const double c0 = -std::log10(2.0 * std::numbers::pi * options.maxHz);
    const double c1 = -std::log10(2.0 * std::numbers::pi * options.minHz);
    simplex[0] = {c0, 0.5 * (c0 + c1), c1};
    for (int k = 0; k < 3; ++k) {
        simplex[k + 1] = simplex[0];
        simplex[k + 1][k] += 0.5;
    }
    std::array<double, 4> value;
    for (int i = 0; i < 4; ++i) value[i] = objective(simplex[i]);
    for (int it = 0; it < options.iterations; ++it) {
        std::array<int, 4> order{0, 1, 2, 3};
        std::sort(order.begin(), order.end(), [&](int a, int b) { return value[a] < value[b]; });
        const int best = order[0], worst = order[3], second = order[2];
        if (std::abs(value[worst] - value[best]) <= 1e-14 * (1.0 + std::abs(value[best]))) break;
        P centroid{0, 0, 0};
        for (int i = 0; i < 3; ++i)
            for (int k = 0; k < 3; ++k) centroid[k] += simplex[order[i]][k] / 3.0;
        auto along = [&](double t) {
            P q;
            for (int k = 0; k < 3; ++k) q[k] = centroid[k] + t * (simplex[worst][k] - centroid[k]);
            return q;
        };
        const P r = along(-1.0);
        const double fr = objective(r);
        if (fr < value[best]) {
            const P e = along(-2.0);
            const double fe = objective(e);
            if (fe < fr) {
                simplex[worst] = e;
                value[worst] = fe;
            } else {
                simplex[worst] = r;
                value[worst] = fr;
            }
        } else if (fr < value[second]) {
            simplex[worst] = r;
            value[worst] = fr;
        } else {
            const bool outside = fr < value[worst];
            const P c = along(outside ? -0.5 : 0.5);
            const double fc = objective(c);
            if (fc < (outside ? fr : value[worst])) {
                simplex[worst] = c;
                value[worst] = fc;
            } else {
                for (int i = 1; i < 4; ++i) {
                    const int j = order[i];
                    for (int k = 0; k < 3; ++k)
                        simplex[j][k] = simplex[best][k] + 0.5 * (simplex[j][k] - simplex[best][k]);
                    value[j] = objective(simplex[j]);
                }
            }
        }
    }
    const int best = static_cast<int>(std::min_element(value.begin(), value.end()) - value.begin());
    std::array<double, 3> tau;
    for (int k = 0; k < 3; ++k) tau[k] = std::pow(10.0, std::clamp(simplex[best][k], pLo, pHi));
    Eigen::VectorXd x;
    problem.solve(tau, &x);

    DebyeFit fit;
    fit.epsInf = 1.0 + x[0];
    fit.sigma = x[4];
    std::array<int, 3> idx{0, 1, 2};
    std::sort(idx.begin(), idx.end(), [&](int a, int b) { return tau[a] < tau[b]; });
    for (int k = 0; k < 3; ++k) {
        fit.tau[k] = tau[idx[k]];
        fit.deltaEps[k] = x[1 + idx[k]];
    }
    for (std::size_t i = 0; i < problem.omega.size(); ++i) {
        const double f = problem.omega[i] / (2.0 * std::numbers::pi);
        const auto ref = dielectricFromPermittivity(problem.target[i], f);
        const auto got = dielectricFromPermittivity(fit.permittivity(f), f);
        fit.maxEpsRelError = std::max(fit.maxEpsRelError, std::abs(got.epsR / ref.epsR - 1.0));
        if (ref.sigma > 0.0) {
            fit.maxSigmaRelError =
                std::max(fit.maxSigmaRelError, std::abs(got.sigma / ref.sigma - 1.0));
        }
    }
    return fit;
}

}  // namespace femo
