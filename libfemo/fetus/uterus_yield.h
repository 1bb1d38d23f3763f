/// @file uterus_yield.h
/// @brief The uterus yielding to a posed fetus (Bibin et al. 2010, sec. VI: a new fetal position
/// needs a cavity of another shape): the amniotic cavity takes the posed fetus in where it
/// presses out, draws in elsewhere so that the intrauterine volume is kept (the fluid is what is
/// left), and the wall and the placenta follow the cavity.
///
/// Model (level sets throughout; negative inside).
///  - Cavity. The new cavity is the smooth union of the segmented cavity drawn in by a and the
///    posed fetus grown by the clearance c:
///        phi_T = smin(phi_cav + a, phi_f - c; k),
///    smin the polynomial smooth minimum of radius k (shape::smoothMin, Quilez), which rounds
///    the seam where the fetus presses out into a bulge of the wall. a is the one value that
///    gives the new cavity the segmented cavity's volume (bisection; the volumes summed on a
///    lattice with the smoothed Heaviside of Osher & Fedkiw 2003, eq. 1.22): the amniotic
///    fluid is incompressible over the minutes of a turn, and a tense uterus draws in evenly
///    around it.
///  - Normal lines. The segmented cavity's distance field carries each surface point q along
///    its normal line q + s n; the new surface meets the line at s = d(q), the outermost root
///    of phi_T(q + s n) (drawn in: d = -a; lifted by the fetus: d > 0).
///  - Wall. The uterus (the wall's level set is its outer surface) lies the rest thickness t_0
///    of each normal line (the distance from its surface point to the uterus's surface, the
///    placenta's included where it lies on the cavity) beyond the new cavity, measured along the
///    new normals:
///    phi_T < leastThicknessFraction t_0(q), phi_T being the distance to the new cavity to within
///    the blend's k/4. So the wall keeps its local thickness where the fetus lifts it, and on a
///    bulge's flanks, where a layer moved along the old normals would thin by the cosine of
///    their slope (and streak where the lines meet). Where a line has no t_0 (on a seam, far out
///    on a bulge), the median is used. A uterus that grows outward is handled by the insertion
///    that follows (femo pose runs before femo insert).
///  - Placenta. It lies on the cavity and moves with it as a layer along the normal lines, less
///    the new cavity. Its thickness along the lines is scaled to keep its volume (incompressible
///    over a turn: where its bed stretches it thins), and the uterus is made to hold it.
/// This is a geometric model of the yield, not a contact solution of the wall's mechanics; the
/// report gives what says whether it is plausible: the volumes before and after, the wall's
/// thickness change along the cavity's normals, the placenta's volume and attachment.
#pragma once

#include <openvdb/openvdb.h>
#include <openvdb/util/NullInterrupter.h>

#include <cstddef>
#include <nlohmann/json.hpp>

namespace femo::fetus {

/// Options of yieldUterus() (defaults in brackets).
struct UterusYieldOptions {
    /// Least distance of the cavity to the fetus, mm [1] (repositionFetus sets it from
    /// RepositionOptions::clearanceMm).
    double clearanceMm = 1.0;
    /// Aimed beyond the clearance, mm [0.6]: the new cavity is resampled from the working voxels
    /// onto the UFU's, and femo pose checks the clearance there
    double safetyMm = 0.6;
    /// Radius k of the smooth minimum that rounds the bulge's seam, mm [3]: a smaller one leaves
    /// a crease, a larger one (a wall's 7 mm) lifts the wall wherever the fetus comes near it
    double blendMm = 3.0;
    double workVoxelMm = 1.0;    ///< voxel of the working level sets, mm [1]
    double volumeVoxelMm = 2.0;  ///< lattice of the volumes that fix a, mm [2]
    /// The cavity's draw-in a at most, mm [20]: a fetus that needs more is refused
    double maxDrawInMm = 20.0;
    /// The uterus's surface lies this fraction of its local rest thickness beyond the new
    /// cavity [1]
    double leastThicknessFraction = 1.0;
};

/// What yieldUterus() did (RepositionReport::uterus).
struct UterusYieldReport {
    bool deformed = false;  ///< the uterus yielded (false: the fetus fitted the cavity as it was)
    bool fitted = false;    ///< the fetus has the clearance in the new cavity (to half a voxel)
    double seconds = 0.0;
    double reachOutsideMm = 0.0;    ///< the posed fetus's deepest reach outside the cavity, mm
    double fetusOutsideMl = 0.0;    ///< the volume the fetus and its clearance add, ml
    double drawInMm = 0.0;          ///< a: the segmented cavity drawn in by this, mm
    double leastClearanceMm = 0.0;  ///< of the fetus's surface in the new cavity, mm
    double contactAreaMm2 = 0.0;    ///< of the new cavity within the clearance of the fetus, mm^2
    // Volumes, ml.
    double cavityVolumeBeforeMl = 0.0, cavityVolumeAfterMl = 0.0;  ///< of the level sets
    double cavityVolumeChangePercent = 0.0;
    double wallVolumeBeforeMl = 0.0, wallVolumeAfterMl = 0.0;  ///< the wall's own tissue
    double placentaVolumeBeforeMl = 0.0, placentaVolumeAfterMl = 0.0;
    double placentaVolumeChangePercent = 0.0;
    /// Of the placenta's basal surface (its side away from the cavity), the share still within a
    /// voxel of the new placenta, percent.
    double placentaAttachedPercent = 0.0;
    /// The placenta's thickness along the cavity's normal lines after, over before: the inverse
    /// of its area's change, which keeps its volume
    double placentaThicknessScale = 1.0;
    // The wall's local thickness (the distance from the cavity's surface to the uterus's), where
    // the wall (not the placenta) bounds the cavity: |t / t_0 - 1| in percent.
    std::size_t thicknessSamples = 0;
    double wallThicknessRestMm = 0.0;  ///< median t_0, mm
    double wallThicknessChangeMedianPercent = 0.0;
    double wallThicknessChangeP95Percent = 0.0;
    double wallThicknessChangeMaxPercent = 0.0;
};

/// @brief @a report as report.json holds it (the members' names in snake case).
nlohmann::json toJson(const UterusYieldReport& report);

/// The yielded uterus: the grids on the cavity's transform.
struct YieldedUterus {
    openvdb::FloatGrid::Ptr wall, placenta, cavity;  ///< placenta null when none was given
    UterusYieldReport report;
};

/// The uterus and the posed fetus yieldUterus() works on.
struct UterusYieldInputs {
    /// The uterine wall's level set (required): the uterus's outer surface, the cavity and the
    /// placenta nested in it (the UFU's nesting rule).
    const openvdb::FloatGrid* wall = nullptr;
    const openvdb::FloatGrid* placenta = nullptr;  ///< placenta level set (may be null)
    /// The cavity (fluid, fetus and cord as segmented) at the UFU's voxels.
    const openvdb::FloatGrid* cavity = nullptr;
    /// The posed fetus, with an interior band at least as deep as it reaches out of the cavity
    /// and an exterior band of 10 mm or more.
    const openvdb::FloatGrid* fetusWide = nullptr;
};

/// @brief Make the cavity take the posed fetus in, the wall and the placenta following (see the
/// file comment).
/// @throw femo::InvalidInput a missing or non-level-set grid, bad options; the fetus cannot be
///        taken in (it needs a draw-in beyond maxDrawInMm)
/// @throw femo::Interrupted
YieldedUterus yieldUterus(const UterusYieldInputs& inputs, const UterusYieldOptions& options = {},
                          openvdb::util::NullInterrupter* interrupter = nullptr);

}  // namespace femo::fetus
