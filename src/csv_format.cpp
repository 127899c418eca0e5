// The CSV text of a float64 table: parallel_dyn.kernels._core.csv_rows, registered
// by module.cpp (pd_bind_csv). Used by parallel_dyn.report.tables.write_csv through
// parallel_dyn.kernels.compiled.csv_rows.
//
// Every value is written as the shortest text that parses back to the same double
// (std::to_chars without a precision: the shortest round-trip digits, in the shorter of
// fixed and scientific notation, e.g. "0.1", "-0", "1e+20", "5e-324", "123"; a large
// integer value whose fixed form is shorter is written exactly, "9223372036854775808"
// for 2^63), so a reader gets the table back bit for bit, as with the Python writer's
// "%.17g", in a sixth to a tenth of its time. Non-finite
// values are written as the Python writer writes them: "inf", "-inf", and "nan" for
// every NaN (its sign and payload are not kept, as "%.17g" keeps neither).
#include <nanobind/nanobind.h>
#include <nanobind/ndarray.h>

#include <charconv>
#include <cmath>
#include <cstddef>
#include <cstdint>
#include <cstring>
#include <stdexcept>
#include <string>
#include <system_error>

namespace nb = nanobind;
using namespace nb::literals;

namespace {

using Table = nb::ndarray<const double, nb::ndim<2>, nb::c_contig, nb::device::cpu>;

// The longest shortest-round-trip text of a double: "-2.2250738585072014e-308".
constexpr std::size_t kMaxValueChars = 24;

// Appends the rows of table (n_rows, n_cols) [C order] to out: values separated by
// ',' and each row ended by '\n'. Returns the end of the text written.
char* format_rows(const double* table, std::size_t rows, std::size_t cols, char* out,
                  char* end) {
  for (std::size_t i = 0; i < rows; ++i) {
    const double* row = table + i * cols;
    for (std::size_t j = 0; j < cols; ++j) {
      const double x = row[j];
      if (std::isnan(x)) {
        std::memcpy(out, "nan", 3);
        out += 3;
      } else {
        const std::to_chars_result r = std::to_chars(out, end, x);
        if (r.ec != std::errc()) throw std::runtime_error("csv_rows: the text buffer is too small");
        out = r.ptr;
      }
      *out++ = j + 1 < cols ? ',' : '\n';
    }
    if (cols == 0) *out++ = '\n';  // an empty row, as numpy.savetxt writes it
  }
  return out;
}

}  // namespace

void pd_bind_csv(nb::module_& m) {
  m.def("csv_rows",
        [](Table table) {
          const std::size_t rows = table.shape(0), cols = table.shape(1);
          const std::size_t per_row = (cols == 0 ? 1 : cols * (kMaxValueChars + 1));
          std::string text(rows * per_row, '\0');
          std::size_t used = 0;
          {
            nb::gil_scoped_release release;
            char* begin = text.data();
            used = static_cast<std::size_t>(
                format_rows(table.data(), rows, cols, begin, begin + text.size()) - begin);
          }
          return nb::bytes(text.data(), used);
        },
        "table"_a,
        "The CSV text of the rows of a C-contiguous float64 table (n_rows, n_cols), as "
        "bytes: values separated by ',', each row ended by '\\n', each value the shortest "
        "decimal that parses back to the same double (std::to_chars); 'inf', '-inf', "
        "and 'nan' for any NaN. The GIL is released while formatting.");
}
