# tillsim's version for `tillsim --version`: project(VERSION), plus `git describe` of the source
# tree when git and a checkout are there at configure time (reconfigure to refresh it).
set(TILLSIM_GIT_DESCRIBE "")
find_package(Git QUIET)
if(GIT_FOUND)
  execute_process(COMMAND ${GIT_EXECUTABLE} describe --tags --always --dirty
                  WORKING_DIRECTORY ${PROJECT_SOURCE_DIR}
                  OUTPUT_VARIABLE TILLSIM_GIT_DESCRIBE
                  OUTPUT_STRIP_TRAILING_WHITESPACE
                  ERROR_QUIET
                  RESULT_VARIABLE _tillsim_git_rc)
  if(NOT _tillsim_git_rc EQUAL 0)
    set(TILLSIM_GIT_DESCRIBE "")
  endif()
endif()
configure_file(${CMAKE_CURRENT_LIST_DIR}/version.h.in ${PROJECT_BINARY_DIR}/generated/tillsim/version.h @ONLY)
message(STATUS "tillsim: version ${PROJECT_VERSION} ${TILLSIM_GIT_DESCRIBE}")
