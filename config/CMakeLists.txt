omnicap_layer(config DEPS omnicap::core PRIVATE_DEPS yaml-cpp fmt::fmt)

# The built-in default rig and scene are compiled into the library so that every tool finds them
# from anywhere.
function(omnicap_embed_text input output_name)
  set(generated "${CMAKE_CURRENT_BINARY_DIR}/generated/${output_name}")
  add_custom_command(
    OUTPUT "${generated}"
    COMMAND ${CMAKE_COMMAND} -DINPUT=${input} -DOUTPUT=${generated}
            -P "${PROJECT_SOURCE_DIR}/cmake/EmbedText.cmake"
    DEPENDS "${input}" "${PROJECT_SOURCE_DIR}/cmake/EmbedText.cmake"
    COMMENT "Embedding ${input}")
  target_sources(omnicap_config PRIVATE "${generated}")
endfunction()
omnicap_embed_text("${CMAKE_CURRENT_SOURCE_DIR}/rigs/sim16.yaml" default_rig_text.inc)
omnicap_embed_text("${CMAKE_CURRENT_SOURCE_DIR}/scenes/indoor.yaml" default_scene_text.inc)
target_include_directories(omnicap_config PRIVATE "${CMAKE_CURRENT_BINARY_DIR}/generated")
target_compile_definitions(
  omnicap_config PRIVATE OMNICAP_DEFAULT_RIG_PATH="config/rigs/sim16.yaml"
                         OMNICAP_DEFAULT_SCENE_PATH="config/scenes/indoor.yaml")
