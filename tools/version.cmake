# Writes the version header; run at build time by the drumseg_version_header
# target so the git hash follows the checkout. Rewrites only on change.
execute_process(COMMAND git -C "${SRC}" rev-parse --short=12 HEAD
                OUTPUT_VARIABLE GIT_HASH OUTPUT_STRIP_TRAILING_WHITESPACE ERROR_QUIET
                RESULT_VARIABLE rc)
if(NOT rc EQUAL 0 OR GIT_HASH STREQUAL "")
  set(GIT_HASH "unknown")
else()
  execute_process(COMMAND git -C "${SRC}" status --porcelain --untracked-files=no
                  OUTPUT_VARIABLE dirty OUTPUT_STRIP_TRAILING_WHITESPACE ERROR_QUIET)
  if(NOT dirty STREQUAL "")
    set(GIT_HASH "${GIT_HASH}-dirty")
  endif()
endif()
set(text "#pragma once\n#define DRUMSEG_VERSION \"${VERSION}\"\n#define DRUMSEG_GIT_HASH \"${GIT_HASH}\"\n")
if(EXISTS "${DST}")
  file(READ "${DST}" old)
endif()
if(NOT "${old}" STREQUAL "${text}")
  file(WRITE "${DST}" "${text}")
endif()
