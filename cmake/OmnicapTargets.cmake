# Shared compile settings for every omnicap target.

set(OMNICAP_WARNINGS
    -Wall -Wextra -Wpedantic -Wshadow -Wnon-virtual-dtor -Woverloaded-virtual
    -Wimplicit-fallthrough -Wformat=2 -Wundef)
if(OMNICAP_WERROR)
  list(APPEND OMNICAP_WARNINGS -Werror)
endif()

set(OMNICAP_SANITIZER_FLAGS -fsanitize=address,undefined -fno-sanitize-recover=all
                            -fno-omit-frame-pointer)

find_program(CCACHE_PROGRAM ccache)
if(CCACHE_PROGRAM)
  set(CMAKE_CXX_COMPILER_LAUNCHER "${CCACHE_PROGRAM}")
endif()

# omnicap_settings(target): warnings, sanitizers. Applied to every target we build.
function(omnicap_settings target)
  target_compile_options(${target} PRIVATE ${OMNICAP_WARNINGS})
  if(OMNICAP_SANITIZE)
    target_compile_options(${target} PRIVATE ${OMNICAP_SANITIZER_FLAGS})
    target_link_options(${target} PRIVATE ${OMNICAP_SANITIZER_FLAGS})
  endif()
endfunction()

# omnicap_layer(NAME DEPS ...): the library of one folder, built from src/*.cpp with public
# headers under include/omnicap/NAME/. A folder with no sources yet is an INTERFACE library so that
# its place in the layering already holds. SOURCES and INCLUDE_DIR name other sources and another
# header folder, for a part of a folder with a library of its own (drivers/' backends,
# pipeline/capture/rig_cameras/).
function(omnicap_layer name)
  cmake_parse_arguments(ARG "" "INCLUDE_DIR" "DEPS;PRIVATE_DEPS;SOURCES" ${ARGN})
  if(ARG_SOURCES)
    set(sources ${ARG_SOURCES})
  else()
    file(GLOB sources CONFIGURE_DEPENDS "${CMAKE_CURRENT_SOURCE_DIR}/src/*.cpp")
  endif()
  set(include_dir "${CMAKE_CURRENT_SOURCE_DIR}/include")
  if(ARG_INCLUDE_DIR)
    set(include_dir "${ARG_INCLUDE_DIR}")
  endif()
  set(target omnicap_${name})
  if(sources)
    add_library(${target} STATIC ${sources})
    target_include_directories(${target} PUBLIC "${include_dir}")
    target_link_libraries(${target} PUBLIC ${ARG_DEPS} PRIVATE ${ARG_PRIVATE_DEPS})
    omnicap_settings(${target})
    if(OMNICAP_SANITIZE)
      target_link_options(${target} PUBLIC ${OMNICAP_SANITIZER_FLAGS})
    endif()
  else()
    add_library(${target} INTERFACE)
    if(EXISTS "${include_dir}")
      target_include_directories(${target} INTERFACE "${include_dir}")
    endif()
    target_link_libraries(${target} INTERFACE ${ARG_DEPS})
  endif()
  add_library(omnicap::${name} ALIAS ${target})
endfunction()
