# Injected into every CMake package of the workspace through -DCMAKE_PROJECT_INCLUDE=<this file>
# (see the colcon defaults written by scripts/setup.sh).
#
# Why: the ROS 2 Jazzy message wheels from PyPI export CMake targets `<pkg>::<pkg>__rosidl_generator_py`
# whose INTERFACE_INCLUDE_DIRECTORIES name directories of the machine the wheels were built on
# (/opt/python/cp311-cp311/include/python3.11 and that machine's numpy include directory). CMake
# refuses, at generate time, any imported target with an include directory that does not exist, so
# rosidl_generate_interfaces() of a package depending on e.g. std_msgs fails with
#   Imported target "std_msgs::std_msgs__rosidl_generator_py" includes non-existent path ...
# The generator adds the real Python and numpy include directories to our own targets itself, so the
# stale entries can simply be dropped. This is done without touching the venv, deferred to the end of
# the configuration of the directory that called project() (after every find_package() there has
# created its imported targets, before generation checks them).
#
# Which targets: imported targets are scoped to the directory whose find_package() created them (unless
# GLOBAL), so the directory property IMPORTED_TARGETS of the top-level directory and of all its
# subdirectories (recursively) is visited. Every imported target is checked, not only the
# *__rosidl_generator_py ones, in case another wheel carries the same defect. Entries containing a
# generator expression are kept untouched (they cannot be checked at configure time), as are relative
# entries (CMake reports those with a clearer message of its own).
# Limitation: a non-GLOBAL imported target created in a subdirectory that does not call project() is not
# visible from the directory where the deferred call runs, so it can be neither read nor edited; it is
# named in a status line instead. ament packages call find_package() at the top level, where everything
# is reachable.

if(CMAKE_VERSION VERSION_LESS "3.19")
  message(WARNING "drop_missing_include_dirs.cmake needs CMake >= 3.19 (cmake_language(DEFER)); "
                  "imported targets with stale include directories are left as they are")
  return()
endif()

function(_heli_drop_missing_include_dirs_of_target target)
  get_target_property(_aliased "${target}" ALIASED_TARGET)
  if(_aliased)
    return()
  endif()
  foreach(_prop INTERFACE_INCLUDE_DIRECTORIES INTERFACE_SYSTEM_INCLUDE_DIRECTORIES)
    get_target_property(_dirs "${target}" ${_prop})
    if(NOT _dirs)
      continue()
    endif()
    set(_kept "")
    set(_dropped "")
    foreach(_dir IN LISTS _dirs)
      if(_dir MATCHES "\\$<" OR NOT IS_ABSOLUTE "${_dir}" OR EXISTS "${_dir}")
        list(APPEND _kept "${_dir}")
      else()
        list(APPEND _dropped "${_dir}")
      endif()
    endforeach()
    if(_dropped)
      set_property(TARGET "${target}" PROPERTY ${_prop} "${_kept}")
      message(VERBOSE "drop_missing_include_dirs: ${target} ${_prop}: dropped ${_dropped}")
    endif()
  endforeach()
endfunction()

function(_heli_drop_missing_include_dirs_in_directory dir)
  get_property(_targets DIRECTORY "${dir}" PROPERTY IMPORTED_TARGETS)
  foreach(_target IN LISTS _targets)
    if(TARGET "${_target}")
      _heli_drop_missing_include_dirs_of_target("${_target}")
    else()
      message(STATUS "drop_missing_include_dirs: imported target ${_target} of directory ${dir} is "
                     "not visible from ${CMAKE_CURRENT_SOURCE_DIR} and was not checked; if CMake reports a "
                     "non-existent include path for it, call find_package() for it at the top level")
    endif()
  endforeach()
  get_property(_subdirs DIRECTORY "${dir}" PROPERTY SUBDIRECTORIES)
  foreach(_subdir IN LISTS _subdirs)
    # A subdirectory that called project() has had its own deferred pass already.
    get_property(_own_pass DIRECTORY "${_subdir}" PROPERTY _HELI_DROP_MISSING_INCLUDE_DIRS_DEFERRED)
    if(NOT _own_pass)
      _heli_drop_missing_include_dirs_in_directory("${_subdir}")
    endif()
  endforeach()
endfunction()

# Runs, deferred, in the scope of the directory that called project(): at that point
# CMAKE_CURRENT_SOURCE_DIR is that directory and all of its subdirectories are configured.
function(_heli_drop_missing_include_dirs)
  _heli_drop_missing_include_dirs_in_directory("${CMAKE_CURRENT_SOURCE_DIR}")
endfunction()

# CMAKE_PROJECT_INCLUDE is included after every project() call, also in subdirectories (which then get
# their own deferred pass over their own, there visible, imported targets); defer once per directory.
get_property(_heli_deferred DIRECTORY PROPERTY _HELI_DROP_MISSING_INCLUDE_DIRS_DEFERRED)
if(NOT _heli_deferred)
  set_property(DIRECTORY PROPERTY _HELI_DROP_MISSING_INCLUDE_DIRS_DEFERRED TRUE)
  cmake_language(DEFER CALL _heli_drop_missing_include_dirs)
endif()
unset(_heli_deferred)
