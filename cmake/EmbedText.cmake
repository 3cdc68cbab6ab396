# Writes the file INPUT as a C++ raw string literal into OUTPUT (used for the built-in rig).
file(READ "${INPUT}" text)
file(WRITE "${OUTPUT}" "R\"omnicap_embedded(${text})omnicap_embedded\"\n")
