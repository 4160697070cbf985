# Writes OUT (a C++ file defining flexctl::kGitRevision) from the current git revision of SRC,
# touching it only when the revision changed, so that a build recompiles one file after a commit
# and nothing when nothing changed. Run at every build by the flexctl_git_revision target.
execute_process(COMMAND git rev-parse --short=12 HEAD
  WORKING_DIRECTORY ${SRC}
  OUTPUT_VARIABLE rev OUTPUT_STRIP_TRAILING_WHITESPACE ERROR_QUIET RESULT_VARIABLE rc)
if(NOT rc EQUAL 0 OR NOT rev)
  set(rev "unknown")
else()
  execute_process(COMMAND git status --porcelain --untracked-files=no
    WORKING_DIRECTORY ${SRC}
    OUTPUT_VARIABLE dirty OUTPUT_STRIP_TRAILING_WHITESPACE ERROR_QUIET)
  if(dirty)
    string(APPEND rev "-dirty")
  endif()
endif()
set(text "#include \"flexctl/version.hpp\"\n\nnamespace flexctl {\nconst char* const kGitRevision = \"${rev}\";\n}  // namespace flexctl\n")
if(EXISTS ${OUT})
  file(READ ${OUT} old)
else()
  set(old "")
endif()
if(NOT old STREQUAL text)
  file(WRITE ${OUT} "${text}")
endif()
