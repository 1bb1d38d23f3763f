/// @file tissue.h
/// @brief The tissue table: ids, names, priorities, colours, dielectric model and density.
///
/// Data, not code: the table ships as libfemo/data/tissues.json (installed to share/femo) and a
/// user may pass their own. Ids follow docs/design.md, Tissues.
#pragma once

#include <array>
#include <cstdint>
#include <string>
#include <vector>

namespace femo {

/// One tissue of the table.
struct Tissue {
    int id = 0;               ///< label value in label maps
    std::string name;         ///< file-safe name, e.g. "fetal_brain"
    std::string description;  ///< human name, e.g. "fetal brain"
    int priority = 0;         ///< higher wins where tissues overlap (inner wins)
    std::array<std::uint8_t, 3> color{128, 128, 128};  ///< sRGB display colour
    std::string gabriel;          ///< row of the Gabriel 1996 table used for eps/sigma
    std::string standIn;          ///< non-empty: why @c gabriel stands in for this tissue
    double constantEpsR = 1.0;    ///< used when @c gabriel is empty (e.g. outside = air)
    double constantSigma = 0.0;   ///< S/m, used when @c gabriel is empty
    double densityKgM3 = 1000.0;  ///< mass density (IT'IS v5), kg/m^3
    std::string densitySource;    ///< IT'IS row the density comes from
};

/// @brief The tissue ids femo's builders label, named as in the shipped table
/// (libfemo/data/tissues.json). A user table given to femo phantom must hold these ids;
/// tests/test_tissue_ids.cpp checks them against the shipped table's names.
namespace tissue {
inline constexpr int kOutside = 0;
inline constexpr int kMaternalBody = 1;
inline constexpr int kMaternalFat = 2;
inline constexpr int kMaternalSkin = 3;
inline constexpr int kMaternalBladder = 4;
inline constexpr int kUterineWall = 10;
inline constexpr int kPlacenta = 11;
inline constexpr int kAmnioticFluid = 12;
inline constexpr int kUmbilicalCord = 13;
inline constexpr int kEndometrium = 14;
inline constexpr int kTrophoblast = 15;
inline constexpr int kYolkSac = 16;
inline constexpr int kGestationalSac = 17;
inline constexpr int kFetalBody = 20;
inline constexpr int kFetalBrain = 21;
inline constexpr int kFetalCsf = 22;
inline constexpr int kFetalSpine = 23;
inline constexpr int kFetalEyes = 24;
inline constexpr int kFetalLungs = 25;
inline constexpr int kFetalHeart = 26;
inline constexpr int kFetalStomach = 27;
inline constexpr int kFetalBladder = 28;
/// The second twin's tissues are the first's plus this (fetus2_body = 40, ...).
inline constexpr int kSecondFetusOffset = 20;
}  // namespace tissue

class TissueTable {
  public:
    TissueTable() = default;
    /// @brief Load a table from a JSON file.
    /// @throw femo::IoError if the file is missing or malformed.
    static TissueTable load(const std::string& path);
    /// @brief The table shipped with femo (searched in $FEMO_DATA_DIR, the install and the
    /// source data folders).
    /// @throw femo::IoError if it cannot be found.
    static const TissueTable& builtin();
    /// @brief Path of a data file shipped with femo (e.g. "gabriel1996-colecole.tsv").
    static std::string dataFile(const std::string& name);
    /// @brief The names (stems) of the .json files of a shipped data folder (e.g. the presets
    /// in "fat_presets"), sorted. @a probe, a file known to be there, locates the folder.
    static std::vector<std::string> dataNames(const std::string& folder, const std::string& probe);
    /// @brief The shipped file @a folder/@a name.json.
    /// @throw femo::InvalidInput (subject: the object @a name) "no such <what> (presets: ...)" for
    /// a name dataNames() does not list
    static std::string dataPreset(const std::string& folder, const std::string& probe,
                                  const std::string& name, const std::string& what);

    const std::vector<Tissue>& tissues() const { return tissues_; }
    /// Null if the id is not in the table.
    const Tissue* byId(int id) const;
    /// Null if the name is not in the table.
    const Tissue* byName(const std::string& name) const;
    /// Tissue name, or "label_<id>" for an id the table lacks.
    std::string nameOf(int id) const;
    /// Priority, or 0 for an id the table lacks.
    int priorityOf(int id) const;
    /// Colour, or a deterministic grey-ish colour for an id the table lacks.
    std::array<std::uint8_t, 3> colorOf(int id) const;
    /// Where the table was read from.
    const std::string& source() const { return source_; }

  private:
    std::vector<Tissue> tissues_;
    std::string source_;
};

}  // namespace femo
