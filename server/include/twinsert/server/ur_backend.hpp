// The physical UR3 cell as a server backend (docs/ur.md): a ur::UrCell built from the cell file's
// "ur" sections. Its clock is the controllers' (pacedByCell), it reports each arm's connection in
// server.info and cell.describe, and it runs start-up for cell.startup.
#pragma once

#include <memory>

#include "twinsert/server/backend.hpp"

namespace twinsert::server {

// Throws core::ModelError when the cell file (cell.source_file) lacks a valid "ur" section, and
// std::invalid_argument when a PC-side port cannot be bound.
std::unique_ptr<Backend> makeUrBackend(const core::CellDescription& cell);

}  // namespace twinsert::server
