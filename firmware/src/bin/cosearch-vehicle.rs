//! `cosearch-vehicle CONFIG`: one vehicle of a team as a Linux process
//! (`cosearch_firmware::process`).

fn main() {
    std::process::exit(cosearch_firmware::process::main_with_args(
        std::env::args_os(),
    ));
}
