/// @file polar_decomposition.h
/// @brief The rotation of a deformation gradient's polar decomposition, which the corotational
/// elements (hexahedral and tetrahedral) take out of each element's deformation.
#pragma once

#include <Eigen/Core>
#include <Eigen/LU>
#include <Eigen/SVD>

namespace femo::sim {

/// @brief The rotation R of the polar decomposition F = R S, a proper rotation (det R = +1).
/// @details From the SVD F = U Sigma V^T, R = U V^T, with the last singular pair flipped when
/// det(U V^T) < 0 (Higham 1986, "Computing the polar decomposition, with applications").
inline Eigen::Matrix3d polarRotation(const Eigen::Matrix3d& F) {
    Eigen::JacobiSVD<Eigen::Matrix3d> svd(F, Eigen::ComputeFullU | Eigen::ComputeFullV);
    Eigen::Matrix3d U = svd.matrixU();
    const Eigen::Matrix3d V = svd.matrixV();
    if ((U * V.transpose()).determinant() < 0.0) U.col(2) *= -1.0;
    return U * V.transpose();
}

}  // namespace femo::sim
