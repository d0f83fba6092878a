# A program of one's own using the installed jointkin (docs/library.md):
#   cmake -S . -B build -DCMAKE_PREFIX_PATH=/where/jointkin/is/installed
cmake_minimum_required(VERSION 3.18)
project(jointkin_consumer LANGUAGES CXX)
set(CMAKE_CXX_STANDARD 17)
if(NOT CMAKE_BUILD_TYPE)
  set(CMAKE_BUILD_TYPE Release)
endif()
find_package(jointkin 0.1 REQUIRED)
add_executable(consumer main.cpp)
target_link_libraries(consumer PRIVATE jointkin::jointkin)
