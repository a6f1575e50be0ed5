" Highlighting of rule files (the same words as editors/vscode/syntaxes/rulelang.tmLanguage.json).
if exists("b:current_syntax") | finish | endif
syntax keyword rulelangDecl behaviour task interface module event command monitor param var input property import element kind
syntax keyword rulelangState state initial
syntax keyword rulelangKeyword on current timeout end of immediately when entry finally stay abort set start cancel timer after activate with priority deadline forever autostart interruptible uninterruptible by in doc do messages from about where valid qos answers selects motion as serial parallel never until reach before or and not send run kill
syntax keyword rulelangConstant true false END
syntax match rulelangComment "#.*$"
syntax region rulelangString start=+"+ skip=+\\.+ end=+"\|$+
syntax match rulelangNumber "\<-\?\d\+\(\.\d\+\)\?\([eE][+-]\?\d\+\)\?\>"
syntax match rulelangType "\<\h\w*\(/\h\w*\)\+\>"
syntax match rulelangArrow "->"
highlight default link rulelangDecl Structure
highlight default link rulelangState Type
highlight default link rulelangKeyword Keyword
highlight default link rulelangConstant Constant
highlight default link rulelangComment Comment
highlight default link rulelangString String
highlight default link rulelangNumber Number
highlight default link rulelangType Type
highlight default link rulelangArrow Operator
let b:current_syntax = "rulelang"
