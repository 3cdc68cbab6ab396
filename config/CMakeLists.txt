omnicap_layer(config DEPS omnicap::core PRIVATE_DEPS yaml-cpp fmt::fmt)

# The built-in default rig is compiled into the library so that every tool finds it from anywhere.
set(OMNICAP_DEFAULT_RIG "${CMAKE_CURRENT_SOURCE_DIR}/rigs/sim16.yaml")
set(generated "${CMAKE_CURRENT_BINARY_DIR}/generated/default_rig_text.inc")
add_custom_command(
  OUTPUT "${generated}"
  COMMAND ${CMAKE_COMMAND} -DINPUT=${OMNICAP_DEFAULT_RIG} -DOUTPUT=${generated}
          -P "${PROJECT_SOURCE_DIR}/cmake/EmbedText.cmake"
  DEPENDS "${OMNICAP_DEFAULT_RIG}" "${PROJECT_SOURCE_DIR}/cmake/EmbedText.cmake"
  COMMENT "Embedding the default rig ${OMNICAP_DEFAULT_RIG}")
target_sources(omnicap_config PRIVATE "${generated}")
target_include_directories(omnicap_config PRIVATE "${CMAKE_CURRENT_BINARY_DIR}/generated")
target_compile_definitions(omnicap_config PRIVATE OMNICAP_DEFAULT_RIG_PATH="config/rigs/sim16.yaml")
