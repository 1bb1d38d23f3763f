// HDF5 writing helpers of the solver exports (see hdf5_writer.h).
#include "libfemo/io/hdf5_writer.h"

#include <algorithm>

#include "libfemo/core/error.h"

namespace femo::io::hdf5 {

hid_t checkId(hid_t id, const std::string& path, const char* what) {
    if (id < 0) throw IoError(Subject::file(path), std::string("HDF5: cannot ") + what);
    return id;
}

void checkStatus(herr_t status, const std::string& path, const char* what) {
    if (status < 0) throw IoError(Subject::file(path), std::string("HDF5: cannot ") + what);
}

/// @brief A creation property list of class @a cls (group or dataset) without the object's
/// modification times, which HDF5 stores by default: the same model then gives the same bytes.
Id untimedCreationList(hid_t cls, const std::string& path) {
    Id plist(checkId(H5Pcreate(cls), path, "create property list"), H5Pclose);
    checkStatus(H5Pset_obj_track_times(plist, 0), path, "switch off object times");
    return plist;
}

Id createFile(const std::string& tempPath, const std::string& path) {
    // No library shutdown at exit: after a failed write (a full disk) the file's id may stay
    // open, and HDF5's atexit handler then crashes closing it. femo closes what it opens.
    static const bool noAtExit = (H5dont_atexit(), true);
    (void)noAtExit;
    H5Eset_auto2(H5E_DEFAULT, nullptr, nullptr);
    const Id fcpl = untimedCreationList(H5P_FILE_CREATE, path);  // the root group's times
    return Id(
        checkId(H5Fcreate(tempPath.c_str(), H5F_ACC_TRUNC, fcpl, H5P_DEFAULT), path, "create file"),
        H5Fclose);
}

Id openRoot(hid_t file, const std::string& path) {
    return Id(checkId(H5Gopen2(file, "/", H5P_DEFAULT), path, "open root group"), H5Gclose);
}

Id createGroup(hid_t file, const std::string& name, const std::string& path) {
    const Id plist = untimedCreationList(H5P_GROUP_CREATE, path);
    return Id(checkId(H5Gcreate2(file, name.c_str(), H5P_DEFAULT, plist, H5P_DEFAULT), path,
                      ("create " + name).c_str()),
              H5Gclose);
}

void flush(hid_t file, const std::string& path) {
    checkStatus(H5Fflush(file, H5F_SCOPE_GLOBAL), path, "flush");
}

Id createDataset(hid_t file, const std::string& name, hid_t type, const std::vector<hsize_t>& dims,
                 bool compress, const std::string& path) {
    Id space(
        checkId(H5Screate_simple(int(dims.size()), dims.data(), nullptr), path, "create dataspace"),
        H5Sclose);
    Id plist = untimedCreationList(H5P_DATASET_CREATE, path);
    if (compress && H5Zfilter_avail(H5Z_FILTER_DEFLATE) > 0) {
        std::vector<hsize_t> chunk = dims;
        chunk[0] = 1;  // one slice per chunk (slabs stream along the first axis)
        checkStatus(H5Pset_chunk(plist, int(chunk.size()), chunk.data()), path, "set chunking");
        checkStatus(H5Pset_deflate(plist, 1), path, "set deflate");
    }
    return Id(checkId(H5Dcreate2(file, name.c_str(), type, space, H5P_DEFAULT, plist, H5P_DEFAULT),
                      path, ("create dataset " + name).c_str()),
              H5Dclose);
}

void writeRows(hid_t dataset, hid_t memType, const std::vector<hsize_t>& dims, int first, int count,
               const void* data, const std::string& path) {
    Id fileSpace(checkId(H5Dget_space(dataset), path, "get dataspace"), H5Sclose);
    std::vector<hsize_t> start(dims.size(), 0), extent = dims;
    start[0] = hsize_t(first);
    extent[0] = hsize_t(count);
    checkStatus(H5Sselect_hyperslab(fileSpace, H5S_SELECT_SET, start.data(), nullptr, extent.data(),
                                    nullptr),
                path, "select hyperslab");
    Id memSpace(checkId(H5Screate_simple(int(extent.size()), extent.data(), nullptr), path,
                        "create memory space"),
                H5Sclose);
    checkStatus(H5Dwrite(dataset, memType, memSpace, fileSpace, H5P_DEFAULT, data), path,
                "write data");
}

void writeVector(hid_t file, const std::string& name, hid_t fileType, hid_t memType,
                 const std::vector<float>& values, const std::string& path) {
    const hsize_t n = values.size();
    Id space(checkId(H5Screate_simple(1, &n, nullptr), path, "create dataspace"), H5Sclose);
    const Id plist = untimedCreationList(H5P_DATASET_CREATE, path);
    Id dataset(
        checkId(H5Dcreate2(file, name.c_str(), fileType, space, H5P_DEFAULT, plist, H5P_DEFAULT),
                path, ("create dataset " + name).c_str()),
        H5Dclose);
    checkStatus(H5Dwrite(dataset, memType, H5S_ALL, H5S_ALL, H5P_DEFAULT, values.data()), path,
                ("write dataset " + name).c_str());
}

void writeStringAttribute(hid_t object, const std::string& name, const std::string& value,
                          const std::string& path) {
    Id type(checkId(H5Tcopy(H5T_C_S1), path, "copy string type"), H5Tclose);
    checkStatus(H5Tset_size(type, std::max<std::size_t>(1, value.size())), path,
                "size string type");
    checkStatus(H5Tset_strpad(type, H5T_STR_NULLPAD), path, "pad string type");
    Id space(checkId(H5Screate(H5S_SCALAR), path, "create attribute space"), H5Sclose);
    Id attribute(checkId(H5Acreate2(object, name.c_str(), type, space, H5P_DEFAULT, H5P_DEFAULT),
                         path, ("create attribute " + name).c_str()),
                 H5Aclose);
    checkStatus(H5Awrite(attribute, type, value.data()), path, ("write attribute " + name).c_str());
}

}  // namespace femo::io::hdf5
