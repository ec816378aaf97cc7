// Reference for watermark.aabb_kernels.std_sort_order (tests/test_aabb.py): the index permutation
// libstdc++ leaves when libigl's igl::sort sorts 0..n-1 by value (std::sort with IndexLessThan),
// and, with "partial", std::partial_sort(first, last, last) (the heap sort introsort falls back to).
//   g++ -O2 -o std_sort_order tests/data/std_sort_order.cpp
//   ./std_sort_order sort|partial < doubles.bin > indices.bin   (raw float64 in, raw int64 out)
#include <algorithm>
#include <cstdint>
#include <cstdio>
#include <cstring>
#include <vector>

int main(int argc, char** argv) {
  std::vector<double> x;
  double v;
  while (std::fread(&v, sizeof v, 1, stdin) == 1) x.push_back(v);
  std::vector<size_t> idx(x.size());
  for (size_t i = 0; i < idx.size(); i++) idx[i] = i;
  auto less = [&](size_t a, size_t b) { return x[a] < x[b]; };
  if (argc > 1 && std::strcmp(argv[1], "partial") == 0)
    std::partial_sort(idx.begin(), idx.end(), idx.end(), less);
  else
    std::sort(idx.begin(), idx.end(), less);
  for (size_t i : idx) {
    int64_t k = static_cast<int64_t>(i);
    std::fwrite(&k, sizeof k, 1, stdout);
  }
  return 0;
}
