# Build rules shared by every firmware part: warning flags, the generated kernels as libraries,
# images (with their identity record, size and float checks) and unit tests that run unchanged
# on the host and under QEMU.

# Hand-written firmware C: the project's flags plus a few that catch embedded mistakes.
set(UVMS_WARNINGS -Wall -Wextra -Wpedantic -Werror -Wdouble-promotion -Wshadow
    -Wstrict-prototypes -Wmissing-prototypes -Wcast-align -Wformat=2 -Wundef)
# Generated C gets exactly the flags the code generator promises (docs/codegen.md).
set(UVMS_GENERATED_WARNINGS -Wall -Wextra -Wpedantic -Werror -Wdouble-promotion)

if(UVMS_BOARD STREQUAL "host")
    set(UVMS_M4F OFF)
    option(UVMS_SANITIZE "host: build with AddressSanitizer and UBSan" ON)
else()
    set(UVMS_M4F ON)
endif()

set(_uvms_fw_dir "${CMAKE_CURRENT_LIST_DIR}/..")

# Per-object stack usage and call graph for `uvms firmware report` (worst-case stack).
if(UVMS_M4F)
    add_compile_options(-ffunction-sections -fdata-sections -fstack-usage -fcallgraph-info=su)
elseif(UVMS_SANITIZE)
    add_compile_options(-fsanitize=address,undefined -fno-sanitize-recover=all
                        -fno-omit-frame-pointer)
    add_link_options(-fsanitize=address,undefined)
endif()

# ---------------------------------------------------------------- generated_c/ as libraries
# The kernel list is read from generated_c/manifest.json, so a regeneration that adds or drops
# a kernel reconfigures the build.
function(uvms_add_generated_libraries)
    set(_gen "${UVMS_GENERATED_DIR}")
    if(NOT EXISTS "${_gen}/manifest.json")
        message(FATAL_ERROR "${_gen}/manifest.json not found: run `uvms generate` first")
    endif()
    set_property(DIRECTORY APPEND PROPERTY CMAKE_CONFIGURE_DEPENDS "${_gen}/manifest.json")
    file(READ "${_gen}/manifest.json" _manifest)
    string(JSON _files GET "${_manifest}" files)
    string(JSON _n LENGTH "${_files}")
    math(EXPR _last "${_n} - 1")
    set(_float_src "")
    set(_double_src "")
    foreach(_i RANGE ${_last})
        string(JSON _path MEMBER "${_files}" ${_i})
        if(_path MATCHES "^float/.*\\.c$")
            list(APPEND _float_src "${_gen}/${_path}")
        elseif(_path MATCHES "^double/.*\\.c$")
            list(APPEND _double_src "${_gen}/${_path}")
        endif()
    endforeach()
    add_library(uvms_kernels_float STATIC ${_float_src})
    target_include_directories(uvms_kernels_float PUBLIC "${_gen}/float" "${_gen}")
    target_compile_options(uvms_kernels_float PRIVATE ${UVMS_GENERATED_WARNINGS})
    if(NOT UVMS_BOARD STREQUAL "host")
        target_link_libraries(uvms_kernels_float PUBLIC m)
        target_compile_options(uvms_kernels_float PRIVATE -ffp-contract=fast)
    else()
        target_link_libraries(uvms_kernels_float PUBLIC m)
        # The double kernels are for host-side tools (software-in-the-loop plants) only.
        add_library(uvms_kernels_double STATIC ${_double_src})
        target_include_directories(uvms_kernels_double PUBLIC "${_gen}/double" "${_gen}")
        target_compile_options(uvms_kernels_double PRIVATE ${UVMS_GENERATED_WARNINGS})
        target_link_libraries(uvms_kernels_double PUBLIC m)
        set_target_properties(uvms_kernels_double PROPERTIES POSITION_INDEPENDENT_CODE ON)
    endif()
    set_target_properties(uvms_kernels_float PROPERTIES POSITION_INDEPENDENT_CODE ON)
    # Headers of generated_c/ outside the kernel directories (uvms_model.h, joint/, protocol/).
    add_library(uvms_generated_headers INTERFACE)
    target_include_directories(uvms_generated_headers INTERFACE "${_gen}")
endfunction()

# ---------------------------------------------------------------- images
# uvms_add_image(<target> FIRMWARE <name> SOURCES <src...> [LIBS <lib...>])
# An executable for the current board with its identity record (fw/image_info.h). On the
# Cortex-M4F boards also <target>.bin and <target>.hex, a map file, and a check run after every
# link: no double-precision helper or double libm function, no malloc, and the size within the
# board's flash and RAM (UVMS_FLASH_BYTES, UVMS_RAM_BYTES set by the board); the figures go to
# <target>.size.json.
function(uvms_add_image target)
    cmake_parse_arguments(A "" "FIRMWARE" "SOURCES;LIBS" ${ARGN})
    if(NOT A_FIRMWARE)
        set(A_FIRMWARE "${target}")
    endif()
    # The identity record, compiled once per image with this image's names.
    add_library(${target}_image_info OBJECT "${_uvms_fw_dir}/common/src/image_info.c")
    target_compile_definitions(${target}_image_info PRIVATE
        "FW_IMAGE_FIRMWARE=\"${A_FIRMWARE}\"" "FW_IMAGE_BOARD=\"${UVMS_BOARD}\""
        "FW_IMAGE_VERSION=\"${PROJECT_VERSION}\"")
    target_compile_options(${target}_image_info PRIVATE ${UVMS_WARNINGS})
    target_link_libraries(${target}_image_info PRIVATE uvms_fw_common_headers uvms_generated_headers)
    add_executable(${target} ${A_SOURCES} $<TARGET_OBJECTS:${target}_image_info>)
    target_compile_options(${target} PRIVATE ${UVMS_WARNINGS})
    target_link_libraries(${target} PRIVATE ${A_LIBS} uvms_fw_common uvms_board uvms_generated_headers)
    if(UVMS_M4F)
        set_target_properties(${target} PROPERTIES SUFFIX ".elf")
        target_link_options(${target} PRIVATE "-Wl,-Map=$<TARGET_FILE_DIR:${target}>/${target}.map")
        add_custom_command(TARGET ${target} POST_BUILD
            COMMAND ${CMAKE_OBJCOPY} -O binary $<TARGET_FILE:${target}> $<TARGET_FILE_DIR:${target}>/${target}.bin
            COMMAND ${CMAKE_OBJCOPY} -O ihex $<TARGET_FILE:${target}> $<TARGET_FILE_DIR:${target}>/${target}.hex
            COMMAND ${CMAKE_COMMAND} -DIMAGE=$<TARGET_FILE:${target}> -DNM=${CMAKE_NM}
                    -DSIZE=${CMAKE_SIZE} -DFLASH_BYTES=${UVMS_FLASH_BYTES}
                    -DRAM_BYTES=${UVMS_RAM_BYTES} -DBOARD=${UVMS_BOARD}
                    -P "${_uvms_fw_dir}/cmake/check_image.cmake"
            VERBATIM)
    endif()
endfunction()

# ---------------------------------------------------------------- unit tests
# uvms_add_test(<name> SOURCES <src...> [LIBS <lib...>] [TIMEOUT <s>])
# A test program (fw/fw_test.h) built as an image for the current board and registered with
# ctest. On qemu-mps2-an386 ctest runs it through QEMU (CMAKE_CROSSCOMPILING_EMULATOR, set by
# the board); the stm32f405 board builds it (size and float checks) but cannot run it here.
function(uvms_add_test name)
    cmake_parse_arguments(A "" "TIMEOUT" "SOURCES;LIBS" ${ARGN})
    if(NOT A_TIMEOUT)
        set(A_TIMEOUT 120)
    endif()
    uvms_add_image(${name} FIRMWARE ${name} SOURCES ${A_SOURCES} LIBS ${A_LIBS})
    if(UVMS_BOARD STREQUAL "stm32f405")
        return()
    endif()
    add_test(NAME ${name} COMMAND ${name})
    # A CPU fault prints "fault: <what> CFSR=..." (boards' board_fault) and exits non-zero; a
    # firmware's own "fault: ..." report of a refused configuration is a tested behaviour.
    set_tests_properties(${name} PROPERTIES TIMEOUT ${A_TIMEOUT}
        FAIL_REGULAR_EXPRESSION "\\[ FAIL \\]|CFSR=|ERROR: AddressSanitizer|runtime error:")
endfunction()
