# Writes version.hpp with the engine version and the git revision of the source tree at build
# time (run by the wiresim_version target on every build; the file changes only when the
# revision does, so nothing is recompiled otherwise).
execute_process(COMMAND git -C "${SRC}" describe --always --dirty
                OUTPUT_VARIABLE WIRESIM_GIT OUTPUT_STRIP_TRAILING_WHITESPACE ERROR_QUIET)
if(NOT WIRESIM_GIT)
  set(WIRESIM_GIT "unknown")
endif()
set(PROJECT_VERSION "${VERSION}")
configure_file("${SRC}/src/version.hpp.in" "${OUT}" @ONLY)
