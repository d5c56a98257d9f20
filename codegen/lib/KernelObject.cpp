// See KernelObject.h.
#include "KernelObject.h"

#include <llvm/IR/LLVMContext.h>
#include <llvm/IR/Metadata.h>
#include <llvm/IR/Module.h>
#include <llvm/Support/raw_ostream.h>

#include "etac/ir/Error.h"

namespace etac::codegen {

namespace {

std::string withoutAttribute(std::string attrs, const std::string &a) {
  for (size_t at; (at = attrs.find("," + a)) != std::string::npos;) attrs.erase(at, a.size() + 1);
  return attrs;
}

}  // namespace

void writeKernelObject(const Halide::Module &m, const Halide::Target &t, const std::string &path) {
  if (!(t.arch == Halide::Target::X86 && t.has_feature(Halide::Target::AVX512_SapphireRapids))) {
    m.compile({{Halide::OutputFileType::object, path}});
    return;
  }
  llvm::LLVMContext context;
  std::unique_ptr<llvm::Module> lm = Halide::compile_module_to_llvm_module(m, context);
  // make_target_machine reads the CPU and attributes from these module flags.
  auto *attrs = llvm::dyn_cast_or_null<llvm::MDString>(lm->getModuleFlag("halide_mattrs"));
  check(attrs != nullptr, "internal: Halide's module for ", path, " has no halide_mattrs flag");
  std::string a = attrs->getString().str();
  for (const char *amx : {"+amx-int8", "+amx-bf16", "+amx-tile"}) a = withoutAttribute(a, amx);
  lm->setModuleFlag(llvm::Module::Warning, "halide_mcpu", llvm::MDString::get(context, "cooperlake"));
  lm->setModuleFlag(llvm::Module::Warning, "halide_mattrs", llvm::MDString::get(context, a));
  std::error_code ec;
  llvm::raw_fd_ostream os(path, ec);
  check(!ec, path, ": cannot write (", ec.message(), ")");
  Halide::compile_llvm_module_to_object(*lm, os);
  os.close();
  check(!os.has_error(), path, ": write failed");
}

Halide::Target jitTarget(const Halide::Target &t) {
  return t.without_feature(Halide::Target::AVX512_SapphireRapids);
}

}  // namespace etac::codegen
