# server/: the twinsert TCP server (JSON-RPC over JSON lines), its job store and journal, the
# control-loop thread and backend selection. docs/protocol.md describes the wire protocol.
find_package(Threads REQUIRED)
# Boost.Asio and Boost.Beast (libboost1.74-dev, header only): one io_context serves the JSON-lines
# port and the viewer's HTTP/WebSocket port.
find_package(Boost 1.74 REQUIRED)

add_library(twinsert_server
  src/address.cpp
  src/auth_limiter.cpp
  src/backend.cpp
  src/cell_methods.cpp
  src/control_loop.cpp
  src/http_routes.cpp
  src/http_server.cpp
  src/insert_request.cpp
  src/job_methods.cpp
  src/jobs.cpp
  src/journal.cpp
  src/json_views.cpp
  src/log.cpp
  src/mock_cell.cpp
  src/server.cpp
  src/server_methods.cpp
  src/session.cpp
  src/planning_methods.cpp
  src/planning_service.cpp
  src/plan_request.cpp
  src/ur_backend.cpp)
add_library(twinsert::server ALIAS twinsert_server)
target_include_directories(twinsert_server PUBLIC include)
target_compile_definitions(twinsert_server
  PUBLIC BOOST_ASIO_NO_DEPRECATED
  PRIVATE TWINSERT_ASSETS_DIR="${TWINSERT_ASSETS_DIR}" TWINSERT_VIEWER_DIR="${PROJECT_SOURCE_DIR}/viewer"
          TWINSERT_VERSION="${PROJECT_VERSION}")
target_link_libraries(twinsert_server
  PUBLIC twinsert::protocol twinsert::core twinsert::compliance twinsert::planning_tamp Boost::headers Threads::Threads
  PRIVATE twinsert_warnings twinsert::ur)

# The twin backend is built when twin/ is part of the build (its target is defined before server/).
if(TARGET twinsert::twin)
  target_sources(twinsert_server PRIVATE src/twin_backend.cpp src/mirror_backend.cpp)
  target_compile_definitions(twinsert_server PRIVATE TWINSERT_SERVER_HAVE_TWIN)
  target_link_libraries(twinsert_server PRIVATE twinsert::twin twinsert::planning_collision)
endif()

add_executable(twinsert-server src/main.cpp)
target_link_libraries(twinsert-server PRIVATE twinsert::server twinsert_warnings)

if(TWINSERT_BUILD_TESTS)
  add_subdirectory(tests)
endif()
