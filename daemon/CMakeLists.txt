# daemon/ is two targets, and the arrow between them points one way:
#   runtime/  flexctl::runtime  what runs on or beside the real-time thread: the control cycle and
#                               its laws, the supervisor, the loop and its real-time setup, the
#                               telemetry writer and the fault report;
#   app/      flexctl::app      the flexctl command line: the subcommands, the service, simulate,
#                               identify, analyze, JSON and figures. It uses the runtime; the
#                               runtime never includes or links anything of it (checked below).
add_subdirectory(runtime)
add_subdirectory(app)
