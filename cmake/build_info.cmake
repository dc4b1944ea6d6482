# cmake -DSOURCE_DIR=... -DTEMPLATE=... -DOUTPUT=... -P build_info.cmake
# Writes OUTPUT from TEMPLATE with the commit of SOURCE_DIR's checkout and
# whether its tracked files differ from it. Run at every build; configure_file
# leaves OUTPUT untouched when nothing changed, so nothing recompiles then.
set(DESAC_COMMIT "unknown")
set(DESAC_DIRTY "-1")  # not a git checkout (a source tarball, an image's copy)
execute_process(COMMAND git -C "${SOURCE_DIR}" rev-parse HEAD
                OUTPUT_VARIABLE commit OUTPUT_STRIP_TRAILING_WHITESPACE RESULT_VARIABLE rc ERROR_QUIET)
if(rc EQUAL 0)
  set(DESAC_COMMIT "${commit}")
  execute_process(COMMAND git -C "${SOURCE_DIR}" status --porcelain --untracked-files=no
                  OUTPUT_VARIABLE changes RESULT_VARIABLE rc ERROR_QUIET)
  if(rc EQUAL 0)
    if(changes STREQUAL "")
      set(DESAC_DIRTY "0")
    else()
      set(DESAC_DIRTY "1")
    endif()
  endif()
endif()
configure_file("${TEMPLATE}" "${OUTPUT}" @ONLY)
