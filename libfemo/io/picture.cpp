#include "picture.h"

#include <ImfChannelList.h>
#include <ImfFrameBuffer.h>
#include <ImfHeader.h>
#include <ImfInputFile.h>
#include <ImfOutputFile.h>
#include <png.h>

#include <cstdio>
#include <memory>

#include "atomic_file.h"
#include "libfemo/core/error.h"

namespace femo::io {

void writePng(const std::string& path, int width, int height,
              const std::vector<std::uint8_t>& rgb) {
    if (width <= 0 || height <= 0 || rgb.size() != std::size_t(width) * height * 3) {
        throw InvalidInput(Subject::file(path), "picture has no pixels");
    }
    AtomicFile file(path);
    FILE* fp = std::fopen(file.path().c_str(), "wb");
    if (!fp) throw IoError(Subject::file(path), "cannot open for writing");
    png_structp png = png_create_write_struct(PNG_LIBPNG_VER_STRING, nullptr, nullptr, nullptr);
    png_infop info = png ? png_create_info_struct(png) : nullptr;
    if (!png || !info || setjmp(png_jmpbuf(png))) {
        png_destroy_write_struct(&png, &info);
        std::fclose(fp);
        throw IoError(Subject::file(path), "PNG encoding failed");
    }
    png_init_io(png, fp);
    png_set_IHDR(png, info, width, height, 8, PNG_COLOR_TYPE_RGB, PNG_INTERLACE_NONE,
                 PNG_COMPRESSION_TYPE_DEFAULT, PNG_FILTER_TYPE_DEFAULT);
    png_write_info(png, info);
    for (int y = 0; y < height; ++y) {
        png_write_row(png, const_cast<png_bytep>(rgb.data() + std::size_t(y) * width * 3));
    }
    png_write_end(png, nullptr);
    png_destroy_write_struct(&png, &info);
    if (std::fclose(fp) != 0) throw IoError(Subject::file(path), "write failed");
    file.commit();
}

std::vector<std::uint8_t> readPng(const std::string& path, int& width, int& height) {
    requireFile(path);
    FILE* fp = std::fopen(path.c_str(), "rb");
    png_structp png = png_create_read_struct(PNG_LIBPNG_VER_STRING, nullptr, nullptr, nullptr);
    png_infop info = png ? png_create_info_struct(png) : nullptr;
    std::vector<std::uint8_t> rgb;
    if (!png || !info || setjmp(png_jmpbuf(png))) {
        png_destroy_read_struct(&png, &info, nullptr);
        std::fclose(fp);
        throw IoError(Subject::file(path), "not a readable PNG");
    }
    png_init_io(png, fp);
    png_read_info(png, info);
    png_set_strip_16(png);
    png_set_strip_alpha(png);
    png_set_palette_to_rgb(png);
    png_set_gray_to_rgb(png);
    png_read_update_info(png, info);
    width = int(png_get_image_width(png, info));
    height = int(png_get_image_height(png, info));
    rgb.resize(std::size_t(width) * height * 3);
    for (int y = 0; y < height; ++y)
        png_read_row(png, rgb.data() + std::size_t(y) * width * 3, nullptr);
    png_destroy_read_struct(&png, &info, nullptr);
    std::fclose(fp);
    return rgb;
}

void writeExr(const std::string& path, int width, int height, const std::vector<float>& values) {
    if (width <= 0 || height <= 0 || values.size() != std::size_t(width) * height) {
        throw InvalidInput(Subject::file(path), "picture has no pixels");
    }
    AtomicFile file(path);
    try {
        Imf::Header header(width, height);
        header.channels().insert("Y", Imf::Channel(Imf::FLOAT));
        Imf::OutputFile out(file.path().c_str(), header);
        Imf::FrameBuffer fb;
        fb.insert("Y", Imf::Slice(Imf::FLOAT, (char*)values.data(), sizeof(float),
                                  sizeof(float) * width));
        out.setFrameBuffer(fb);
        out.writePixels(height);
    } catch (const std::exception& e) {
        throw IoError(Subject::file(path), std::string("EXR encoding failed: ") + e.what());
    }
    file.commit();
}

std::vector<float> readExr(const std::string& path, int& width, int& height) {
    requireFile(path);
    try {
        Imf::InputFile in(path.c_str());
        const auto dw = in.header().dataWindow();
        width = dw.max.x - dw.min.x + 1;
        height = dw.max.y - dw.min.y + 1;
        std::vector<float> values(std::size_t(width) * height);
        Imf::FrameBuffer fb;
        char* base = (char*)(values.data() - dw.min.x - dw.min.y * width);
        fb.insert("Y", Imf::Slice(Imf::FLOAT, base, sizeof(float), sizeof(float) * width));
        in.setFrameBuffer(fb);
        in.readPixels(dw.min.y, dw.max.y);
        return values;
    } catch (const std::exception& e) {
        throw IoError(Subject::file(path), std::string("not a readable EXR: ") + e.what());
    }
}

}  // namespace femo::io
