cmake_minimum_required(VERSION 3.18)
project(jointkin VERSION 0.1.0 LANGUAGES CXX)

if(NOT CMAKE_BUILD_TYPE AND NOT CMAKE_CONFIGURATION_TYPES)
  set(CMAKE_BUILD_TYPE Release CACHE STRING "Build type" FORCE)
endif()
set(CMAKE_CXX_STANDARD 17)
set(CMAKE_CXX_STANDARD_REQUIRED ON)
set(CMAKE_CXX_EXTENSIONS OFF)
set(CMAKE_EXPORT_COMPILE_COMMANDS ON)

option(JOINTKIN_BUILD_TESTS "Build the GoogleTest suite" ON)
option(JOINTKIN_BUILD_BENCH "Build the Google Benchmark target jointkin_bench" ON)
option(JOINTKIN_NATIVE "Optimise for the build machine (-march=native)" OFF)

include(GNUInstallDirs)
include(CMakePackageConfigHelpers)

find_package(Threads REQUIRED)
find_package(Eigen3 3.3 REQUIRED NO_MODULE)
find_package(Ceres 2.1 REQUIRED)
find_package(CLI11 REQUIRED)
find_package(spdlog REQUIRED)
find_package(nlohmann_json 3.10 REQUIRED)
find_path(FCCP_INCLUDE_DIR libfccp/csv.h REQUIRED)

add_compile_options(-Wall -Wextra -Wno-unused-parameter)
# scripts/test.sh --sanitize: everything built with ASan + UBSan.
option(JOINTKIN_SANITIZE "Build with AddressSanitizer and UndefinedBehaviorSanitizer" OFF)
if(JOINTKIN_SANITIZE)
  add_compile_options(-fsanitize=address,undefined -fno-sanitize-recover=undefined
                      -fno-omit-frame-pointer -g1)
  # Under ASan, Eigen stops trusting malloc's 16-byte alignment and uses its own
  # aligned allocator, whose free() then misreads Eigen objects allocated by the
  # (uninstrumented) Ceres library: ASan reported heap-buffer-overflows in
  # ceres::GradientChecker's results. glibc's malloc on LP64 (and ASan's) is
  # 16-byte aligned, so the assumption stays as in the normal build.
  add_compile_definitions(EIGEN_MALLOC_ALREADY_ALIGNED=1)
  add_link_options(-fsanitize=address,undefined)
endif()
if(JOINTKIN_NATIVE)
  add_compile_options(-march=native)
endif()

file(GLOB_RECURSE JOINTKIN_CORE_SOURCES CONFIGURE_DEPENDS src/jointkin/*.cpp)
# The library: libjointkin.a, exported as jointkin::jointkin (public API:
# src/jointkin/jointkin.hpp). Position-independent so the Python module can
# link it.
add_library(jointkin_core STATIC ${JOINTKIN_CORE_SOURCES})
add_library(jointkin::core ALIAS jointkin_core)
add_library(jointkin::jointkin ALIAS jointkin_core)
set_target_properties(jointkin_core PROPERTIES OUTPUT_NAME jointkin EXPORT_NAME jointkin
                      POSITION_INDEPENDENT_CODE ON)
target_include_directories(jointkin_core PUBLIC
  $<BUILD_INTERFACE:${PROJECT_SOURCE_DIR}/src> $<INSTALL_INTERFACE:${CMAKE_INSTALL_INCLUDEDIR}>)
target_include_directories(jointkin_core SYSTEM PRIVATE ${FCCP_INCLUDE_DIR})
target_compile_definitions(jointkin_core PUBLIC JOINTKIN_VERSION="${PROJECT_VERSION}")
target_link_libraries(jointkin_core PUBLIC Eigen3::Eigen Ceres::ceres spdlog::spdlog
                      nlohmann_json::nlohmann_json Threads::Threads)

# fast-cpp-csv-parser copies file names with strncpy into fixed buffers.
if(CMAKE_CXX_COMPILER_ID STREQUAL "GNU")
  set_source_files_properties(src/jointkin/io/trial_csv.cpp PROPERTIES COMPILE_OPTIONS -Wno-stringop-truncation)
endif()
# The filter pass: sqrt and friends need not set errno (no branch per call).
set_source_files_properties(src/jointkin/estimation/filter.cpp src/jointkin/estimation/chain_filter.cpp
                            PROPERTIES COMPILE_OPTIONS -fno-math-errno)

file(GLOB JOINTKIN_APP_SOURCES CONFIGURE_DEPENDS apps/jointkin/*.cpp)
add_executable(jointkin ${JOINTKIN_APP_SOURCES})
target_link_libraries(jointkin PRIVATE jointkin::core CLI11::CLI11)
# --plot runs share/jointkin/plot.py beside the binary's folder, as installed;
# the build tree gets the same layout (build/share/jointkin/plot.py).
configure_file(scripts/plot.py ${PROJECT_BINARY_DIR}/share/jointkin/plot.py COPYONLY)

# The Python module `jointkin` (pybind11; on when pybind11 is found).
# The Debian Python (numpy from python3-numpy) unless told otherwise.
if(NOT DEFINED Python3_EXECUTABLE AND EXISTS /usr/bin/python3)
  set(Python3_EXECUTABLE /usr/bin/python3)
endif()
set(PYBIND11_FINDPYTHON ON)
find_package(pybind11 CONFIG QUIET)
option(JOINTKIN_PYTHON "Build the Python module (needs pybind11-dev)" ${pybind11_FOUND})
if(JOINTKIN_PYTHON)
  if(NOT pybind11_FOUND)
    message(FATAL_ERROR "JOINTKIN_PYTHON needs pybind11 (pybind11-dev, python3-pybind11)")
  endif()
  pybind11_add_module(jointkin_python NO_EXTRAS src/python/jointkin_module.cpp)
  set_target_properties(jointkin_python PROPERTIES OUTPUT_NAME jointkin
                        LIBRARY_OUTPUT_DIRECTORY ${PROJECT_BINARY_DIR}/python)
  target_link_libraries(jointkin_python PRIVATE jointkin::core)
  # Debian's layout: PREFIX/lib/python3/dist-packages (on sys.path for /usr).
  set(JOINTKIN_PYTHON_INSTALL_DIR lib/python3/dist-packages
      CACHE STRING "Where the Python module is installed, relative to the prefix")
  install(TARGETS jointkin_python LIBRARY DESTINATION ${JOINTKIN_PYTHON_INSTALL_DIR})
endif()

if(JOINTKIN_BUILD_TESTS)
  enable_testing()
  find_package(GTest REQUIRED)
  include(GoogleTest)
  file(GLOB JOINTKIN_TEST_SOURCES CONFIGURE_DEPENDS tests/*.cpp tests/regression/*.cpp)
  add_executable(jointkin_tests ${JOINTKIN_TEST_SOURCES})
  target_link_libraries(jointkin_tests PRIVATE jointkin::core GTest::gtest_main)
  target_compile_definitions(jointkin_tests PRIVATE
    JOINTKIN_EXE="$<TARGET_FILE:jointkin>"
    JOINTKIN_SOURCE_DIR="${PROJECT_SOURCE_DIR}")
  add_dependencies(jointkin_tests jointkin)
  # Under the sanitizers the estimators run several times slower: the
  # heaviest cases took over 300 s there (scripts/test.sh --sanitize).
  if(JOINTKIN_SANITIZE)
    set(JOINTKIN_TEST_TIMEOUT 1500)
  else()
    set(JOINTKIN_TEST_TIMEOUT 300)
  endif()
  gtest_discover_tests(jointkin_tests DISCOVERY_TIMEOUT 60 PROPERTIES TIMEOUT ${JOINTKIN_TEST_TIMEOUT})
  # Install, CMake package, example consumer and .deb (tests/package_test.sh);
  # not for the sanitized build (the consumer would need the sanitizer runtime).
  if(NOT JOINTKIN_SANITIZE)
    add_test(NAME Package.InstallConsumerDeb
             COMMAND ${PROJECT_SOURCE_DIR}/tests/package_test.sh ${PROJECT_SOURCE_DIR} ${PROJECT_BINARY_DIR}
                     "$<$<BOOL:${JOINTKIN_PYTHON}>:${Python3_EXECUTABLE}>")
    set_tests_properties(Package.InstallConsumerDeb PROPERTIES TIMEOUT 600)
    # scripts/slurm_array.sh on a real one-node Slurm (tests/slurm; skipped,
    # saying why, where Slurm cannot start).
    if(Python3_EXECUTABLE)
      add_test(NAME Slurm.EndToEnd
               COMMAND ${Python3_EXECUTABLE} ${PROJECT_SOURCE_DIR}/tests/slurm/test_slurm.py
                       --exe $<TARGET_FILE:jointkin>)
      set_tests_properties(Slurm.EndToEnd PROPERTIES TIMEOUT 600 SKIP_RETURN_CODE 77 RUN_SERIAL TRUE)
    endif()
  endif()
  if(JOINTKIN_PYTHON)
    add_test(NAME Python.pytest
             COMMAND ${Python3_EXECUTABLE} -m pytest -q -p no:cacheprovider ${PROJECT_SOURCE_DIR}/tests/python)
    set_tests_properties(Python.pytest PROPERTIES TIMEOUT 300 ENVIRONMENT
      "PYTHONPATH=${PROJECT_BINARY_DIR}/python;JOINTKIN_EXE=$<TARGET_FILE:jointkin>")
    # Every shell command and Python example in README.md and docs/*.md, as
    # written (tests/docs/run_examples.py; its exceptions listed there).
    add_test(NAME Docs.ExamplesRun
             COMMAND ${Python3_EXECUTABLE} ${PROJECT_SOURCE_DIR}/tests/docs/run_examples.py
                     --exe $<TARGET_FILE:jointkin>)
    set_tests_properties(Docs.ExamplesRun PROPERTIES TIMEOUT 900 ENVIRONMENT
      "JOINTKIN_PYTHONPATH=${PROJECT_BINARY_DIR}/python")
    # The report JSON's keys, nesting and order as docs/conventions.md lists
    # them (tests/docs/check_report_keys.py).
    add_test(NAME Docs.ReportKeys
             COMMAND ${Python3_EXECUTABLE} ${PROJECT_SOURCE_DIR}/tests/docs/check_report_keys.py
                     --exe $<TARGET_FILE:jointkin>)
    set_tests_properties(Docs.ReportKeys PROPERTIES TIMEOUT 300)
  endif()
endif()

# libFuzzer targets for the readers (clang only; scripts/fuzz.sh builds and runs them).
option(JOINTKIN_FUZZ "Build the libFuzzer targets (needs clang and libfuzzer-14-dev)" OFF)
if(JOINTKIN_FUZZ)
  if(NOT CMAKE_CXX_COMPILER_ID MATCHES "Clang")
    message(FATAL_ERROR "JOINTKIN_FUZZ needs clang (CXX=clang++)")
  endif()
  # The readers alone (io/ and the Euler sequences they name), instrumented.
  file(GLOB JOINTKIN_IO_SOURCES CONFIGURE_DEPENDS src/jointkin/io/*.cpp)
  add_library(jointkin_io_fuzz STATIC ${JOINTKIN_IO_SOURCES} src/jointkin/math/euler.cpp
              src/jointkin/model/imu_trial.cpp src/jointkin/model/chain_trial.cpp
              src/jointkin/anatomy/knee_json.cpp)
  target_include_directories(jointkin_io_fuzz PUBLIC src)
  target_include_directories(jointkin_io_fuzz SYSTEM PRIVATE ${FCCP_INCLUDE_DIR})
  target_link_libraries(jointkin_io_fuzz PUBLIC Eigen3::Eigen spdlog::spdlog nlohmann_json::nlohmann_json Threads::Threads)
  set(JOINTKIN_FUZZ_FLAGS -g -O1 -fno-omit-frame-pointer -fsanitize=address,undefined
      -fno-sanitize-recover=undefined)
  target_compile_options(jointkin_io_fuzz PRIVATE ${JOINTKIN_FUZZ_FLAGS} -fsanitize=fuzzer-no-link)
  foreach(target fuzz_trial_csv fuzz_imu_formats fuzz_reference fuzz_json fuzz_chain_csv
                 fuzz_knee_calibration fuzz_trial_arrays)
    add_executable(${target} tests/fuzz/${target}.cpp)
    target_compile_options(${target} PRIVATE ${JOINTKIN_FUZZ_FLAGS} -fsanitize=fuzzer)
    target_link_options(${target} PRIVATE -fsanitize=fuzzer,address,undefined)
    target_link_libraries(${target} PRIVATE jointkin_io_fuzz)
  endforeach()
endif()

if(JOINTKIN_BUILD_BENCH)
  find_package(benchmark QUIET)
  if(benchmark_FOUND)
    add_executable(jointkin_bench apps/bench/jointkin_bench.cpp)
    target_link_libraries(jointkin_bench PRIVATE jointkin::core benchmark::benchmark)
  else()
    message(STATUS "Google Benchmark not found: jointkin_bench is not built")
  endif()
endif()

# Install: bin/jointkin, lib/libjointkin.a, include/jointkin/**.hpp,
# share/jointkin/plot.py, the man page, and the CMake package
# (find_package(jointkin) -> jointkin::jointkin).
install(TARGETS jointkin_core EXPORT jointkinTargets ARCHIVE DESTINATION ${CMAKE_INSTALL_LIBDIR})
install(TARGETS jointkin RUNTIME DESTINATION ${CMAKE_INSTALL_BINDIR})
install(DIRECTORY src/jointkin DESTINATION ${CMAKE_INSTALL_INCLUDEDIR} FILES_MATCHING PATTERN "*.hpp")
install(FILES scripts/plot.py DESTINATION ${CMAKE_INSTALL_DATADIR}/jointkin)
install(EXPORT jointkinTargets NAMESPACE jointkin:: FILE jointkinTargets.cmake
        DESTINATION ${CMAKE_INSTALL_LIBDIR}/cmake/jointkin)
# (The template is written here: the top level holds no cmake/ folder.)
file(WRITE ${PROJECT_BINARY_DIR}/jointkinConfig.cmake.in [=[
# find_package(jointkin): the imported target jointkin::jointkin (a static
# library; its dependencies come from the Debian packages listed in README).
@PACKAGE_INIT@

include(CMakeFindDependencyMacro)
find_dependency(Threads)
find_dependency(Eigen3 3.3 NO_MODULE)
find_dependency(Ceres 2.1)
find_dependency(spdlog)
find_dependency(nlohmann_json 3.10)

include("${CMAKE_CURRENT_LIST_DIR}/jointkinTargets.cmake")
check_required_components(jointkin)
]=])
configure_package_config_file(${PROJECT_BINARY_DIR}/jointkinConfig.cmake.in
  ${PROJECT_BINARY_DIR}/jointkinConfig.cmake INSTALL_DESTINATION ${CMAKE_INSTALL_LIBDIR}/cmake/jointkin)
write_basic_package_version_file(${PROJECT_BINARY_DIR}/jointkinConfigVersion.cmake
  COMPATIBILITY SameMinorVersion)
install(FILES ${PROJECT_BINARY_DIR}/jointkinConfig.cmake ${PROJECT_BINARY_DIR}/jointkinConfigVersion.cmake
        DESTINATION ${CMAKE_INSTALL_LIBDIR}/cmake/jointkin)

# The man page, from --help and --version (help2man, when installed).
find_program(HELP2MAN help2man)
if(HELP2MAN)
  add_custom_command(OUTPUT ${PROJECT_BINARY_DIR}/jointkin.1
    COMMAND ${HELP2MAN} --no-info --no-discard-stderr --help-option=--help-all
            --name "drift-free 3-D joint angles from two body-worn IMUs"
            --output ${PROJECT_BINARY_DIR}/jointkin.1 $<TARGET_FILE:jointkin>
    DEPENDS jointkin VERBATIM)
  add_custom_target(jointkin_man ALL DEPENDS ${PROJECT_BINARY_DIR}/jointkin.1)
  install(FILES ${PROJECT_BINARY_DIR}/jointkin.1 DESTINATION ${CMAKE_INSTALL_MANDIR}/man1)
else()
  message(STATUS "help2man not found: no man page")
endif()

# cpack -G DEB: one package with the tool, the library and its headers.
set(CPACK_PACKAGE_NAME jointkin)
set(CPACK_PACKAGE_VENDOR "jointkin")
set(CPACK_PACKAGE_CONTACT "jointkin developers <jointkin@localhost>")
set(CPACK_PACKAGE_DESCRIPTION_SUMMARY "Drift-free 3-D joint angles from two body-worn IMUs")
set(CPACK_PACKAGING_INSTALL_PREFIX /usr)
set(CPACK_DEBIAN_FILE_NAME DEB-DEFAULT)
set(CPACK_DEBIAN_PACKAGE_SHLIBDEPS ON)
set(CPACK_DEBIAN_PACKAGE_SECTION science)
# For find_package(jointkin): the libraries its CMake package links.
# The Python module needs numpy; plots need matplotlib.
set(CPACK_DEBIAN_PACKAGE_RECOMMENDS
    "libceres-dev, libeigen3-dev, libspdlog-dev, nlohmann-json3-dev, python3-numpy, python3-matplotlib")
include(CPack)
