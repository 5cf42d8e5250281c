// GoogleTest main that holds Kokkos initialised for all tests.
#include <gtest/gtest.h>

#include "runtime.hpp"

int main(int argc, char** argv) {
  ::testing::InitGoogleTest(&argc, argv);
  drumseg::Runtime runtime;
  return RUN_ALL_TESTS();
}
