// Einsum as a chain of existing ops. Each operand carries one label per dim
// (a letter, or an ellipsis position); operands are contracted left to right,
// two at a time:
//   - a label that appears in one operand only and is not needed later (by a
//     later operand or the output) is summed out of it first (ReduceSum);
//   - the pair's labels are then batch (in both, needed later), contracted (in
//     both, not needed later), or kept from one side only;
//   - one contracted label with at most one kept label per side is a MatMul
//     ([batch, a, c] x [batch, c, b], a size-1 dim standing in for a missing
//     side), the shape of `bf,bfd->bd` and of matrix products;
//   - anything else is a broadcast Mul over the union of the labels followed
//     by a ReduceSum of the contracted ones: always right, if larger.
// A label repeated within one operand takes its diagonal first (see
// diagonals()). A final Transpose puts the labels in the output's order. Ellipsis dims
// broadcast as in numpy: an operand with fewer of them aligns them right, and
// a size-1 dim broadcasts through Mul and MatMul.
#include "Einsum.h"

#include <algorithm>
#include <cctype>
#include <set>

#include "etac/ir/Error.h"

namespace etac::onnx_import {

namespace {

// Labels: letters keep their character code (>= 'A'); ellipsis position j
// (0 = leftmost of the broadcast dims) is j, below any letter.
using Label = int;
using Labels = std::vector<Label>;

struct Term {
  std::string letters;  // with '.' standing for the ellipsis, once at most
  bool ellipsis = false;
};

Term parseTerm(const std::string &t, const std::string &equation) {
  Term r;
  for (size_t i = 0; i < t.size(); ++i) {
    char ch = t[i];
    if (std::isalpha(static_cast<unsigned char>(ch))) {
      r.letters += ch;
    } else if (t.compare(i, 3, "...") == 0) {
      if (r.ellipsis) fail("equation '", equation, "': '...' appears twice in term '", t, "'");
      r.ellipsis = true;
      r.letters += '.';
      i += 2;
    } else {
      fail("equation '", equation, "': unexpected character '", std::string(1, ch), "' in term '", t, "'");
    }
  }
  return r;
}

// The labels of a term for an operand of rank `rank`, with `numEllipsis`
// the broadcast rank over all operands.
Labels termLabels(const Term &t, size_t rank, size_t numEllipsis, const std::string &term,
                  const std::string &equation) {
  size_t numLetters = t.letters.size() - (t.ellipsis ? 1 : 0);
  if (t.ellipsis ? rank < numLetters : rank != numLetters)
    fail("equation '", equation, "': term '", term, "' does not match an operand of rank ", rank);
  size_t e = rank - numLetters;
  Labels r;
  for (char ch : t.letters) {
    if (ch != '.') {
      r.push_back(ch);
      continue;
    }
    for (size_t j = numEllipsis - e; j < numEllipsis; ++j) r.push_back(static_cast<Label>(j));
  }
  return r;
}

std::vector<std::string> split(const std::string &s, char sep) {
  std::vector<std::string> r(1);
  for (char ch : s) {
    if (ch == sep)
      r.emplace_back();
    else
      r.back() += ch;
  }
  return r;
}

bool contains(const Labels &l, Label x) {
  return std::find(l.begin(), l.end(), x) != l.end();
}

size_t position(const Labels &l, Label x) {
  return std::find(l.begin(), l.end(), x) - l.begin();
}

class Lowering {
 public:
  explicit Lowering(const EmitOp &emit) : emit_(emit) {}

  struct Operand {
    Value *v;
    Labels labels;
  };

  Value *constInts(const std::vector<int64_t> &xs) {
    Tensor t = Tensor::fromVector<int64_t>(DType::I64, {static_cast<int64_t>(xs.size())}, xs);
    return emit_("Constant", {}, {{"value", t}});
  }

  // Sums the dims labelled `drop` out of `x`.
  Operand reduce(Operand x, const Labels &drop) {
    std::vector<int64_t> axes;
    Labels kept;
    for (size_t i = 0; i < x.labels.size(); ++i) {
      if (contains(drop, x.labels[i]))
        axes.push_back(static_cast<int64_t>(i));
      else
        kept.push_back(x.labels[i]);
    }
    if (axes.empty()) return x;
    return {emit_("ReduceSum", {x.v, constInts(axes)}, {{"keepdims", int64_t(0)}}), kept};
  }

  // Permutes `x` so that its labels come in `order` (a permutation of them).
  Operand transpose(Operand x, const Labels &order) {
    if (x.labels == order) return x;
    std::vector<int64_t> perm;
    for (Label l : order) perm.push_back(static_cast<int64_t>(position(x.labels, l)));
    return {emit_("Transpose", {x.v}, {{"perm", perm}}), order};
  }

  // The diagonals of `x` for each label it repeats ("ii->i", "...ii->...i"):
  // the two dims moved last, multiplied by the identity of their size
  // (EyeLike of a [n, n] ConstantOfShape, n read from Shape so a symbolic n
  // works) and the last one summed out.
  Operand diagonals(Operand x) {
    for (;;) {
      size_t p = 0, q = 0;
      for (size_t i = 0; i < x.labels.size() && !q; ++i)
        for (size_t j = i + 1; j < x.labels.size(); ++j)
          if (x.labels[i] == x.labels[j]) {
            p = i, q = j;
            break;
          }
      if (!q) return x;
      Label l = x.labels[p];
      std::vector<int64_t> perm;
      Labels moved;
      for (size_t i = 0; i < x.labels.size(); ++i)
        if (i != p && i != q) perm.push_back(static_cast<int64_t>(i)), moved.push_back(x.labels[i]);
      perm.push_back(static_cast<int64_t>(p));
      perm.push_back(static_cast<int64_t>(q));
      Value *t = x.v;
      if (perm != identity(perm.size())) t = emit_("Transpose", {x.v}, {{"perm", perm}});
      Value *dims = emit_("Gather", {emit_("Shape", {x.v}, {}), constInts({int64_t(p), int64_t(q)})},
                          {{"axis", int64_t(0)}});
      Tensor zero(x.v->type.dtype, {1});
      Value *eye = emit_("EyeLike", {emit_("ConstantOfShape", {dims}, {{"value", zero}})}, {});
      int64_t last = static_cast<int64_t>(moved.size()) + 1;
      Value *d =
          emit_("ReduceSum", {emit_("Mul", {t, eye}, {}), constInts({last})}, {{"keepdims", int64_t(0)}});
      moved.push_back(l);
      x = {d, moved};
    }
  }

  static std::vector<int64_t> identity(size_t n) {
    std::vector<int64_t> r(n);
    for (size_t i = 0; i < n; ++i) r[i] = static_cast<int64_t>(i);
    return r;
  }

  // `x` laid out over `all` (a superset of its labels, in that order): its
  // own labels permuted into that order, size-1 dims for the others.
  Value *spread(Operand x, const Labels &all) {
    Labels own;
    std::vector<int64_t> missing;
    for (size_t i = 0; i < all.size(); ++i) {
      if (contains(x.labels, all[i]))
        own.push_back(all[i]);
      else
        missing.push_back(static_cast<int64_t>(i));
    }
    Value *v = transpose(x, own).v;
    if (!missing.empty()) v = emit_("Unsqueeze", {v, constInts(missing)}, {});
    return v;
  }

  Operand contract(Operand a, Operand b, const Labels &neededLater) {
    Labels batch, contracted, aKeep, bKeep;
    for (Label l : a.labels) {
      if (!contains(b.labels, l))
        aKeep.push_back(l);
      else if (contains(neededLater, l))
        batch.push_back(l);
      else
        contracted.push_back(l);
    }
    for (Label l : b.labels)
      if (!contains(a.labels, l)) bKeep.push_back(l);
    Labels result = batch;
    result.insert(result.end(), aKeep.begin(), aKeep.end());
    result.insert(result.end(), bKeep.begin(), bKeep.end());

    if (contracted.size() == 1 && aKeep.size() <= 1 && bKeep.size() <= 1) {
      // [batch, a|1, c] x [batch, c, b|1] -> [batch, a|1, b|1]
      Labels aOrder = batch, bOrder = batch;
      aOrder.insert(aOrder.end(), aKeep.begin(), aKeep.end());
      aOrder.push_back(contracted[0]);
      bOrder.push_back(contracted[0]);
      bOrder.insert(bOrder.end(), bKeep.begin(), bKeep.end());
      int64_t nb = static_cast<int64_t>(batch.size());
      Value *av = transpose(a, aOrder).v, *bv = transpose(b, bOrder).v;
      std::vector<int64_t> squeeze;
      if (aKeep.empty()) {
        av = emit_("Unsqueeze", {av, constInts({nb})}, {});
        squeeze.push_back(nb);
      }
      if (bKeep.empty()) {
        bv = emit_("Unsqueeze", {bv, constInts({nb + 1})}, {});
        squeeze.push_back(nb + 1);
      }
      Value *m = emit_("MatMul", {av, bv}, {});
      if (!squeeze.empty()) m = emit_("Squeeze", {m, constInts(squeeze)}, {});
      return {m, result};
    }
    Labels all = result;
    all.insert(all.end(), contracted.begin(), contracted.end());
    Operand prod{emit_("Mul", {spread(a, all), spread(b, all)}, {}), all};
    return reduce(prod, contracted);
  }

 private:
  const EmitOp &emit_;
};

}  // namespace

Value *lowerEinsum(const std::string &equationIn, const std::vector<Value *> &inputs, const EmitOp &emit) {
  std::string equation;
  for (char ch : equationIn)
    if (!std::isspace(static_cast<unsigned char>(ch))) equation += ch;
  size_t arrow = equation.find("->");
  std::string lhs = equation.substr(0, arrow);
  std::vector<std::string> termText = split(lhs, ',');
  if (termText.size() != inputs.size())
    fail("equation '", equationIn, "' has ", termText.size(), " operand terms for ", inputs.size(),
         " inputs");
  if (inputs.empty()) fail("needs at least one input");

  std::vector<Term> terms;
  size_t numEllipsis = 0;
  for (size_t k = 0; k < inputs.size(); ++k) {
    terms.push_back(parseTerm(termText[k], equationIn));
    const TensorType &t = inputs[k]->type;
    if (!t.ranked) fail("input ", k, " has an unknown rank");
    size_t numLetters = terms[k].letters.size() - (terms[k].ellipsis ? 1 : 0);
    if (terms[k].ellipsis && t.rank() >= numLetters)
      numEllipsis = std::max(numEllipsis, t.rank() - numLetters);
  }
  std::vector<Lowering::Operand> ops;
  std::map<Label, int> uses;
  for (size_t k = 0; k < inputs.size(); ++k) {
    Labels l = termLabels(terms[k], inputs[k]->type.rank(), numEllipsis, termText[k], equationIn);
    for (Label x : l) ++uses[x];  // "ii" uses i twice: implicitly a trace
    ops.push_back({inputs[k], l});
  }
  Lowering low(emit);
  for (auto &op : ops) op = low.diagonals(op);

  Labels out;
  if (arrow == std::string::npos) {
    // Implicit output: the broadcast dims, then the letters used once, sorted.
    for (size_t j = 0; j < numEllipsis; ++j) out.push_back(static_cast<Label>(j));
    for (const auto &[l, n] : uses)
      if (l >= 'A' && n == 1) out.push_back(l);
  } else {
    std::string rhs = equation.substr(arrow + 2);
    if (rhs.find("->") != std::string::npos || rhs.find(',') != std::string::npos)
      fail("equation '", equationIn, "' has a malformed output term '", rhs, "'");
    Term t = parseTerm(rhs, equationIn);
    if (!t.ellipsis && numEllipsis > 0)
      fail("equation '", equationIn, "': the output has no '...' for the operands' broadcast dims");
    for (char ch : t.letters) {
      if (ch == '.') {
        for (size_t j = 0; j < numEllipsis; ++j) out.push_back(static_cast<Label>(j));
        continue;
      }
      if (!uses.count(ch))
        fail("equation '", equationIn, "': output index '", std::string(1, ch), "' is in no operand");
      if (contains(out, ch))
        fail("equation '", equationIn, "': output index '", std::string(1, ch), "' is repeated");
      out.push_back(ch);
    }
  }

  // Labels needed after operand k: the output's and those of operands > k.
  auto neededAfter = [&](size_t k) {
    Labels n = out;
    for (size_t j = k + 1; j < ops.size(); ++j) n.insert(n.end(), ops[j].labels.begin(), ops[j].labels.end());
    return n;
  };
  auto sumUnneeded = [&](Lowering::Operand x, const Labels &needed) {
    Labels drop;
    for (Label l : x.labels)
      if (!contains(needed, l)) drop.push_back(l);
    return low.reduce(x, drop);
  };
  Lowering::Operand acc = sumUnneeded(ops[0], neededAfter(0));
  for (size_t k = 1; k < ops.size(); ++k) {
    Labels later = neededAfter(k);
    Labels needA = later, needB = later;
    needA.insert(needA.end(), ops[k].labels.begin(), ops[k].labels.end());
    needB.insert(needB.end(), acc.labels.begin(), acc.labels.end());
    Lowering::Operand b = sumUnneeded(ops[k], needB);
    acc = low.contract(sumUnneeded(acc, needA), b, later);
  }
  acc = low.transpose(acc, out);
  // A result that is an operand itself ("ij->ij") still needs a value of its own.
  if (acc.v == inputs[0] && ops.size() == 1) acc.v = emit("Identity", {acc.v}, {});
  return acc.v;
}

}  // namespace etac::onnx_import
