// The named tissue ids of core/tissue.h against the shipped tissue table, so that neither can
// drift from the other.
#include <gtest/gtest.h>

#include <set>
#include <string>
#include <utility>
#include <vector>

#include "libfemo/core/tissue.h"

using namespace femo;

TEST(TissueIds, NamedConstantsMatchTheShippedTable) {
    const TissueTable table = TissueTable::load(TissueTable::dataFile("tissues.json"));
    const std::vector<std::pair<int, std::string>> named{
        {tissue::kOutside, "outside"},
        {tissue::kMaternalBody, "maternal_body"},
        {tissue::kMaternalFat, "maternal_fat"},
        {tissue::kMaternalSkin, "maternal_skin"},
        {tissue::kMaternalBladder, "maternal_bladder"},
        {tissue::kUterineWall, "uterine_wall"},
        {tissue::kPlacenta, "placenta"},
        {tissue::kAmnioticFluid, "amniotic_fluid"},
        {tissue::kUmbilicalCord, "umbilical_cord"},
        {tissue::kEndometrium, "endometrium"},
        {tissue::kTrophoblast, "trophoblast"},
        {tissue::kYolkSac, "yolk_sac"},
        {tissue::kGestationalSac, "gestational_sac"},
        {tissue::kFetalBody, "fetal_body"},
        {tissue::kFetalBrain, "fetal_brain"},
        {tissue::kFetalCsf, "fetal_csf"},
        {tissue::kFetalSpine, "fetal_spine"},
        {tissue::kFetalEyes, "fetal_eyes"},
        {tissue::kFetalLungs, "fetal_lungs"},
        {tissue::kFetalHeart, "fetal_heart"},
        {tissue::kFetalStomach, "fetal_stomach"},
        {tissue::kFetalBladder, "fetal_bladder"}};
    std::set<int> ids;
    for (const auto& [id, name] : named) {
        const Tissue* t = table.byId(id);
        ASSERT_NE(t, nullptr) << "the table lacks id " << id << " (" << name << ")";
        EXPECT_EQ(t->name, name) << "id " << id;
        EXPECT_TRUE(ids.insert(id).second) << "id " << id << " named twice";
    }
    // the second twin: every fetal tissue, offset, named fetus2_<organ>
    for (const auto& [id, name] : named) {
        if (id < tissue::kFetalBody) continue;
        const int second = id + tissue::kSecondFetusOffset;
        const Tissue* t = table.byId(second);
        ASSERT_NE(t, nullptr) << "the table lacks id " << second << " (second " << name << ")";
        EXPECT_EQ(t->name, "fetus2_" + name.substr(std::string("fetal_").size())) << second;
        EXPECT_EQ(t->priority, table.byId(id)->priority) << second;
        EXPECT_EQ(ids.count(second), 0u) << "id " << second << " overlaps a first-fetus id";
    }
    // and every id of the shipped table has a name here (22 named + 9 second-fetus ids)
    EXPECT_EQ(table.tissues().size(), named.size() + 9);
}
