// jointkin CLI: the library's messages in the command line's words.
//
// The library names a setting in parentheses by its own name, "(gyr_unit
// deg/s)", or opens a bad setting's message with it ("loss: unknown ...").
// The CLI shows its flags there instead; everything it logs goes through this.
#pragma once

#include <memory>
#include <string>
#include <string_view>

#include <spdlog/sinks/sink.h>

namespace jointkin::cli {

/// `text` with the library's setting names replaced by the CLI's flags.
std::string cliWording(std::string_view text);

/// A sink that rewrites each message with cliWording() and hands it on.
std::shared_ptr<spdlog::sinks::sink> wordingSink(std::shared_ptr<spdlog::sinks::sink> inner);

}  // namespace jointkin::cli
