# Native unit tests of the portable core, the offline twin of `pio test -e native`.
# Each folder tests/native/test_*/ is one test program (as PlatformIO builds them).
cmake_minimum_required(VERSION 3.16)
project(strapdown_native CXX)
set(CMAKE_CXX_STANDARD 11)
set(CMAKE_CXX_STANDARD_REQUIRED ON)
set(CMAKE_CXX_EXTENSIONS ON)
# make test-native-asan: the same tests with UBSan + ASan, any finding aborts the test
option(SD_SANITIZE "build the core and the tests with -fsanitize=undefined,address" OFF)
if(SD_SANITIZE)
  add_compile_options(-fsanitize=undefined,address -fno-sanitize-recover=all -fno-omit-frame-pointer)
  add_link_options(-fsanitize=undefined,address)
endif()
find_package(GTest REQUIRED)
find_package(Threads REQUIRED)
enable_testing()

set(CORE_DIR ${CMAKE_CURRENT_SOURCE_DIR}/../../firmware/lib/strapdown)
file(GLOB CORE_SOURCES CONFIGURE_DEPENDS ${CORE_DIR}/*.cpp)
add_library(strapdown_core STATIC ${CORE_SOURCES})
target_include_directories(strapdown_core PUBLIC ${CORE_DIR})
target_compile_options(strapdown_core PRIVATE -Wall -Wextra -Werror -fno-exceptions)
# The core's C++11 promise is enforced here (-std=gnu++11 -Werror): PlatformIO's env:native
# builds everything as C++17, which its googletest 1.17 needs (platformio.ini).
set_target_properties(strapdown_core PROPERTIES CXX_STANDARD 11 CXX_STANDARD_REQUIRED ON CXX_EXTENSIONS ON)

file(GLOB TEST_DIRS LIST_DIRECTORIES true CONFIGURE_DEPENDS ${CMAKE_CURRENT_SOURCE_DIR}/test_*)
foreach(dir ${TEST_DIRS})
  if(IS_DIRECTORY ${dir})
    get_filename_component(name ${dir} NAME)
    file(GLOB srcs CONFIGURE_DEPENDS ${dir}/*.cpp)
    add_executable(${name} ${srcs})
    target_include_directories(${name} PRIVATE ${CMAKE_CURRENT_SOURCE_DIR})
    target_compile_options(${name} PRIVATE -Wall -Wextra)
    target_link_libraries(${name} strapdown_core GTest::gtest Threads::Threads)
    add_test(NAME ${name} COMMAND ${name})
  endif()
endforeach()
