#include "libfemo/core/point_index.h"

#include <nanoflann.hpp>

namespace femo {

// The adaptor types are Impl's own: a type of an anonymous namespace as Impl's field would give
// Impl internal linkage in part (GCC's -Wsubobject-linkage when a unity build includes this file).
struct PointIndex::Impl {
    struct Cloud {
        const std::vector<openvdb::Vec3d>* pts;
        std::size_t kdtree_get_point_count() const { return pts->size(); }
        double kdtree_get_pt(std::size_t i, std::size_t d) const { return (*pts)[i][d]; }
        template <class BBox>
        bool kdtree_get_bbox(BBox&) const {
            return false;
        }
    };
    using Tree = nanoflann::KDTreeSingleIndexAdaptor<nanoflann::L2_Simple_Adaptor<double, Cloud>,
                                                     Cloud, 3, std::uint32_t>;
    Cloud cloud;
    Tree tree;
    explicit Impl(const std::vector<openvdb::Vec3d>& p)
        : cloud{&p}, tree(3, cloud, nanoflann::KDTreeSingleIndexAdaptorParams(16)) {
        tree.buildIndex();
    }
};

PointIndex::PointIndex(const std::vector<openvdb::Vec3d>& points)
    : impl_(std::make_unique<Impl>(points)) {}
PointIndex::~PointIndex() = default;
std::size_t PointIndex::size() const {
    return impl_->cloud.pts->size();
}
const std::vector<openvdb::Vec3d>& PointIndex::points() const {
    return *impl_->cloud.pts;
}

void PointIndex::knn(const openvdb::Vec3d& q, std::size_t k, std::vector<std::uint32_t>& indices,
                     std::vector<double>& squaredDistances) const {
    k = std::min(k, size());
    indices.resize(k);
    squaredDistances.resize(k);
    if (k == 0) return;
    const std::size_t found =
        impl_->tree.knnSearch(q.asPointer(), k, indices.data(), squaredDistances.data());
    indices.resize(found);
    squaredDistances.resize(found);
}

void PointIndex::radius(const openvdb::Vec3d& q, double r, std::vector<std::uint32_t>& indices,
                        std::vector<double>& squaredDistances) const {
    // nanoflann's L2 radius search compares SQUARED distances: pass r^2.
    thread_local std::vector<std::pair<std::uint32_t, double>> matches;  // no allocation per query
    matches.clear();
    nanoflann::SearchParams params(32, 0.f, false);
    impl_->tree.radiusSearch(q.asPointer(), r * r, matches, params);
    indices.resize(matches.size());
    squaredDistances.resize(matches.size());
    for (std::size_t i = 0; i < matches.size(); ++i) {
        indices[i] = matches[i].first;
        squaredDistances[i] = matches[i].second;
    }
}

}  // namespace femo
